"""`transvisdrone aot-eval`: Airborne Object Tracking challenge metrics of a results.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .options import non_negative_int


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="AOT challenge metrics (EDR, HFAR, FPPI, AFDR) of a results.json",
                              description="Score AOT detections against groundtruth.json as the "
                                          "challenge did.")
    p.add_argument("--gt", required=True, type=Path, help="the challenge's groundtruth.json (or .json.gz)")
    p.add_argument("--results", required=True, type=Path,
                   help="results.json: [{img_name, detections: [{x, y, w, h, s, track_id}]}], "
                        "(x, y) = box centre")
    p.add_argument("--min-score", type=float, default=0.0,
                   help="drop detections scored below this (default 0)")
    p.add_argument("--min-track-len", type=non_negative_int, default=0,
                   help="keep a detection only once its track is this many frames old (default 0: off)")
    p.add_argument("--json-out", type=Path, help="also write the full report, with every encounter, as JSON")
    p.set_defaults(func=run)


def _fmt(value: object, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def format_report(report: dict) -> str:
    """The report as a readable table."""
    lines = [
        f"AOT metrics at min score {report['min_score']:g}, min track length {report['min_track_len']}",
        f"  flights {report['flights']}, images {report['images']}, detections kept {report['detections']}",
        f"  FPPI  {_fmt(report['fppi'], 6)}  ({report['false_positives']} false positives"
        f" / {report['images']} images)",
        f"  HFAR  {_fmt(report['hfar'], 3)} per flight hour  ({report['false_tracks']} tracks"
        " with a false positive)",
        f"  AFDR  {_fmt(report['afdr'])}  ({report['afdr_matched']} / {report['afdr_objects']}"
        " planned objects"
        f" within {_fmt(report['afdr_max_range_m'], 0)} m)",
        "",
        f"  {'encounters':<16}{'valid':>6}{'EDR (tracking)':>18}{'EDR (detection)':>19}",
    ]
    groups = [("all", report)] + [(f"{h} horizon", g) for h, g in report["by_horizon"].items()]
    for name, g in groups:
        tracking = f"{g['detected']} = {_fmt(g['edr'])}"
        detection = f"{g['detected_detection_only']} = {_fmt(g['edr_detection'])}"
        lines.append(f"  {name:<16}{g['encounters']:>6}{tracking:>18}{detection:>19}")
    lines.append(f"  ({report['encounters_found']} encounters found, {report['encounters']} valid:"
                 " >= 30 rows and within 330 m; official EDR = tracking)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..airborne.metrics import evaluate_airborne, load_groundtruth, load_results

    gt = load_groundtruth(args.gt)
    report = evaluate_airborne(gt, load_results(args.results, gt), min_score=args.min_score,
                               min_track_len=args.min_track_len)
    print(format_report(report))
    if args.json_out is not None:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
        print(f"report written to {args.json_out}")
    return 0
