"""The three-way protocol: score detectors densely on the validation or test split of the Svanström
development half, keep one JSON row per (split, detector), count how often the test split was looked at,
and print the table of RESULTS.md.

The split is `configs/svanstrom-3way.yaml` (`python tools/make_svanstrom_yaml.py --three-way`): train
237 videos; validation 133 (60 with drones); test 90 (30 with drones), the test blocks chosen by id before
any result on them was seen. Choices (recipes, thresholds, fusion, soups) are made on `val`; `test` is
scored once per candidate for shipping, and every such scoring is logged in `benchmarks/protocol/test_looks.csv`.

Rows come from predictions files written by `transvisdrone val --out DIR` (DIR/predictions.json) or by
`benchmarks/peer_yolov8.py predict --out FILE`, both on every 4th frame (the Dogfight protocol), drone
and confuser videos together; all rows are scored by the same code (`ablation.score`): AP50 (11-point and
COCO 101-point), P / R at best F1, false alarms per confuser frame at confidence 0.25, AP50 per camera and
recall by box size.

    transvisdrone val --data configs/svanstrom-3way.yaml --split val --every 4 --cache-max-side 320 \\
        --threads 2 --out runs/protocol/shipped-val
    python benchmarks/protocol.py score shipped runs/protocol/shipped-val/predictions.json --split val \\
        --budget "181 min, 2 cores (5 stages + verifier)"
    python benchmarks/protocol.py table --split val

The high-resolution copies (`tools/make_high_resolution.py --data configs/svanstrom-3way.yaml --split val
--out runs/high-resolution/val`: each camera's videos side by side, 1920x1024, lossless) are scored with
the defaults, so tiles at the weights' scale, and their rows hold COCO AP50 and recall / precision at
conf 0.25, all and per camera, with frames/s:

    transvisdrone val --data runs/high-resolution/val/data.yaml --split val --every 4 --out runs/protocol/hr-val
    python benchmarks/protocol.py score shipped runs/protocol/hr-val/predictions.json --split high-resolution-val \
        --mosaics runs/high-resolution/val/mosaics.json --timing runs/protocol/hr-val/metrics.json
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ablation import FPPI_CONF, camera, score  # noqa: E402

from transvisdrone.commands.options import positive_int  # noqa: E402
from transvisdrone.metrics.evaluate import evaluate  # noqa: E402
from transvisdrone.metrics.predictions_file import read_predictions_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "configs" / "svanstrom-3way.yaml"
RESULTS = ROOT / "benchmarks" / "protocol"
SPLITS = ("val", "test", "camera-shift-val", "camera-shift-test", "high-resolution-val", "high-resolution-test")
#: The default threshold users run at: recall and precision are reported there beside AP.
DEFAULT_CONF = 0.25


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_split(predictions: list, split: str) -> None:
    """Refuse a predictions file whose videos are not all of `split` of the three-way YAML (a camera-shift
    split has the same video names as the split it was built from; a high-resolution one is checked by
    `check_mosaics`)."""
    base = split.removeprefix("camera-shift-")
    names = {Path(v).with_suffix("").as_posix() for v in yaml.safe_load(DATA.read_text())[base]}
    stray = sorted({p.video for p in predictions} - names)
    if stray:
        raise SystemExit(f"predictions hold {len(stray)} video(s) outside split {base!r} of {DATA.name}, "
                         f"e.g. {stray[0]!r}")


def check_mosaics(predictions: list, split: str, mosaics: dict) -> dict[str, str]:
    """Refuse a high-resolution copy that was not built from `split` of the three-way YAML, or predictions
    of other videos than its mosaics; returns each mosaic's camera (`ir` or `visible`, all its tiles')."""
    base = split.removeprefix("high-resolution-")
    names = {Path(v).with_suffix("").as_posix() for v in yaml.safe_load(DATA.read_text())[base]}
    if mosaics.get("split") != base or any(t not in names for m in mosaics["mosaics"].values() for t in m["tiles"]):
        raise SystemExit(f"the mosaics were not built from split {base!r} of {DATA.name} (make_high_resolution.py "
                         f"--data {DATA.relative_to(ROOT)} --split {base})")
    stray = sorted({p.video for p in predictions} - set(mosaics["mosaics"]))
    if stray:
        raise SystemExit(f"predictions hold {len(stray)} video(s) that are not mosaics of the copy, e.g. {stray[0]!r}")
    return {name: camera(m["tiles"][0]) for name, m in mosaics["mosaics"].items()}


def at_default_threshold(truths: list, predictions: list) -> dict[str, float | None]:
    """COCO AP50, and recall and precision at `DEFAULT_CONF` (IoU 0.5), of scored frames."""
    metrics = evaluate(truths, predictions)
    above = metrics.curves.confidence >= DEFAULT_CONF
    return {"ap50_coco": metrics.ap50_coco,
            "recall_at_default": float(metrics.curves.recall[above][-1]) if above.any() else 0.0,
            "precision_at_default": float(metrics.curves.precision[above][-1]) if above.any() else None,
            "targets": metrics.targets, "scored_frames": metrics.frames}


def high_resolution_row(truths: list, predictions: list, cameras: dict[str, str]) -> dict[str, object]:
    """A high-resolution copy's row: `at_default_threshold` of all mosaics and of each camera's (a mosaic
    mixes drone and confuser videos, so false alarms are read off the precision)."""
    by_camera = {c: at_default_threshold([t for t in truths if cameras[t.video] == c],
                                         [p for p in predictions if cameras[p.video] == c])
                 for c in sorted(set(cameras[t.video] for t in truths))}
    return {**at_default_threshold(truths, predictions), "by_camera": by_camera}


def log_test_look(results: Path, name: str, split: str, sha: str) -> int:
    """Append one line to the test-look log under `results`; returns how many times `split` has now been
    scored."""
    log = results / "test_looks.csv"
    new = not log.is_file()
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a", newline="") as f:
        writer = csv.writer(f)
        if new:
            writer.writerow(["utc", "split", "row", "predictions_sha256"])
        writer.writerow([time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), split, name, sha])
    return test_looks(results, split)


def test_looks(results: Path, split: str) -> int:
    """How many times `split` was scored, by the log under `results`."""
    log = results / "test_looks.csv"
    if not log.is_file():
        return 0
    with open(log, newline="") as f:
        return sum(row["split"] == split for row in csv.DictReader(f))


def shift_group(video: str, shift: dict) -> str:
    """`ir`, `ir-inverted` or `visible`: how the camera-shift copy changed a video (its `shift.json` entry)."""
    if camera(video) != "ir":
        return camera(video)
    return "ir-inverted" if shift["videos"][video]["invert"] else "ir"


def ap50_by_shift(truths: list, predictions: list, shift: dict) -> dict[str, float]:
    """AP50 (11-point) of the thermal videos kept at their polarity, the inverted ones and the visible ones
    of a camera-shift copy, confuser videos included."""
    groups = sorted({shift_group(t.video, shift) for t in truths})
    return {g: evaluate([t for t in truths if shift_group(t.video, shift) == g],
                        [p for p in predictions if shift_group(p.video, shift) == g]).ap50 for g in groups}


def score_command(args: argparse.Namespace) -> None:
    """`score`: one row from a predictions file."""
    path = Path(args.predictions)
    contents = read_predictions_file(path)
    high_resolution = args.split.startswith("high-resolution-")
    if high_resolution and args.mosaics is None:
        raise SystemExit(f"--split {args.split} needs --mosaics: the copy's mosaics.json")
    cameras = check_mosaics(contents.predictions, args.split, json.loads(args.mosaics.read_text())) \
        if high_resolution else None
    if not high_resolution:
        check_split(contents.predictions, args.split)
    keep = [i for i, t in enumerate(contents.truths) if t.frame % args.every == 0]
    if not keep:
        raise SystemExit(f"{path}: no scored frame is a multiple of --every {args.every}")
    truths, predictions = [contents.truths[i] for i in keep], [contents.predictions[i] for i in keep]
    row = {"row": args.name, "split": args.split, "budget": args.budget, "notes": args.notes,
           "predictions": str(path), "predictions_sha256": file_sha256(path),
           "every": math.gcd(*(t.frame for t in truths)) or args.every,  # the spacing of the scored frames
           **(high_resolution_row(truths, predictions, cameras) if cameras else score(truths, predictions))}
    if args.timing is not None:
        timing = json.loads(args.timing.read_text())
        row["scored_per_second"], row["frames_per_second"] = timing.get("fps"), timing.get("fps_processed")
        row["ran"] = timing.get("ran")
    if args.shift is not None:
        row["ap50_by_shift"] = ap50_by_shift(truths, predictions, json.loads(args.shift.read_text()))
    out = args.results / args.split / f"{args.name}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(row, indent=1))
    if args.split.endswith("test"):
        looks = log_test_look(args.results, args.name, args.split, row["predictions_sha256"])
        print(f"{args.split} has now been scored {looks} time(s) ({args.results / 'test_looks.csv'})")
    print(format_high_resolution({args.name: row}) if cameras else format_table({args.name: row}))
    if args.shift is not None:
        print("AP50 (11-pt) by shift: " + ", ".join(f"{g} {_fmt(v)}" for g, v in row["ap50_by_shift"].items()))
    print(f"row: {out}")


def _fmt(value: object, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def format_table(rows: dict[str, dict]) -> str:
    """Markdown table of rows (name -> row) of one split."""
    bins = list(next(iter(rows.values()))["recall_by_size"])
    head = ("| detector | budget | AP50 (COCO) | AP50 (11-pt) | P | R | FPPI confusers @" f"{FPPI_CONF}"
            " | AP50 ir (11-pt) | AP50 visible (11-pt) | " + " | ".join(f"R {b} px" for b in bins)
            + " | frames | boxes |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, r in rows.items():
        cams = r["ap50_by_camera"]
        cells = [name, r.get("budget") or "–", _fmt(r["ap50_coco"]), _fmt(r["ap50"]), _fmt(r["precision"]),
                 _fmt(r["recall"]), _fmt(r["fppi_confusers"], 4), _fmt(cams.get("ir")), _fmt(cams.get("visible"))]
        cells += [_fmt(r["recall_by_size"][b]) for b in bins] + [r["scored_frames"], r["targets"]]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def format_high_resolution(rows: dict[str, dict]) -> str:
    """Markdown table of rows of a high-resolution copy: COCO AP50 and recall / precision at the default
    threshold, all and per camera, with frames/s through backbone + neck."""
    cams = sorted({c for r in rows.values() for c in r["by_camera"]})
    head = ("| detector | COCO AP50 | R / P @" f"{DEFAULT_CONF}" " | " + " | ".join(
        f"{c} COCO AP50 | {c} R / P @{DEFAULT_CONF}" for c in cams) + " | frames/s | frames | boxes |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, r in rows.items():
        cells = [name, _fmt(r["ap50_coco"]), f"{_fmt(r['recall_at_default'])} / {_fmt(r['precision_at_default'])}"]
        for c in cams:
            m = r["by_camera"].get(c, {})
            cells += [_fmt(m.get("ap50_coco")),
                      f"{_fmt(m.get('recall_at_default'))} / {_fmt(m.get('precision_at_default'))}"]
        cells += [_fmt(r.get("frames_per_second"), 2), r["scored_frames"], r["targets"]]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def table_command(args: argparse.Namespace) -> None:
    """`table`: every row of a split, in `--order` first."""
    folder = args.results / args.split
    rows = {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}
    if not rows:
        raise SystemExit(f"no rows under {folder}")
    ordered = [n for n in args.order if n in rows] + [n for n in rows if n not in args.order]
    table = format_high_resolution if args.split.startswith("high-resolution-") else format_table
    print(table({n: rows[n] for n in ordered}))
    if args.split.endswith("test"):
        print(f"\n{args.split} scored {test_looks(args.results, args.split)} time(s) in all "
              f"({args.results / 'test_looks.csv'}).")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("score", help="one row from a predictions file")
    s.add_argument("name", help="row name (e.g. shipped, yolov8n-60min)")
    s.add_argument("predictions", help="predictions.json of `transvisdrone val` or of peer_yolov8.py predict")
    s.add_argument("--split", choices=SPLITS, required=True)
    s.add_argument("--budget", default="", help="training budget, in words (minutes, cores, epochs)")
    s.add_argument("--notes", default="")
    s.add_argument("--every", type=positive_int, default=1,
                   help="score only the frames whose number is a multiple of K (an every-4th file at every 8th: "
                        "exact, each prediction sees only its own clip)")
    s.add_argument("--shift", type=Path, help="shift.json of a camera-shift copy: adds AP50 of its thermal "
                   "videos kept at their polarity, the inverted ones and the visible ones")
    s.add_argument("--mosaics", type=Path, help="mosaics.json of a high-resolution copy "
                   "(tools/make_high_resolution.py; needed for the high-resolution splits)")
    s.add_argument("--timing", type=Path, help="metrics.json of the `transvisdrone val` run: adds its frames/s")
    s.add_argument("--results", type=Path, default=RESULTS, help="rows folder (default benchmarks/protocol)")
    s.set_defaults(func=score_command)
    t = sub.add_parser("table", help="the Markdown table of a split's rows")
    t.add_argument("--split", choices=SPLITS, default="val")
    t.add_argument("--order", nargs="*", default=[])
    t.add_argument("--results", type=Path, default=RESULTS, help="rows folder (default benchmarks/protocol)")
    t.set_defaults(func=table_command)
    args = parser.parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()
