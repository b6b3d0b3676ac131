"""`transvisdrone demo`: the shipped detector and its verifier streaming over the two real drone clips
shipped with the package (or your video), scored against their labels, writing annotated mp4s, the
detections, a contact sheet and a summary (`transvisdrone.demo`)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .options import TILE_SCALE_HELP, device, img_size, positive_int, probability, tile_scale
from .run_summary import run_settings
from .threads_args import add_threads_argument, apply_threads
from .verifier_args import add_verifier_arguments, verifier_choice


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="run the shipped detector on two real drone clips (or --source VIDEO)")
    p.add_argument("--source", help="a video file, frame folder or camera index (default: the shipped thermal and "
                                    "visible clips)")
    p.add_argument("--labels", type=Path, help="with --source: its Dogfight/NPS label file, to score against")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--weights", help="weights file (default: the shipped weights)")
    p.add_argument("--img", type=img_size, help="input size (default: the size the weights were trained at; each "
                   "frame's own size for weights trained on native windows)")
    p.add_argument("--tile-scale", type=tile_scale, default="auto", metavar="S", help=TILE_SCALE_HELP)
    p.add_argument("--conf", type=probability, default=0.25, help="score threshold (default 0.25)")
    p.add_argument("--frames", type=positive_int, help="stop each clip after this many frames (default: all)")
    p.add_argument("--device", type=device, default="cpu", help="cpu, cuda, cuda:N or mps (default cpu)")
    add_verifier_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_threads_argument(p, "stream")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..api import Detector
    from ..demo import clip_metrics, contact_sheet, demo_sources, run_clip
    from ..inference.scale_choice import tile_option
    from ..inference.tiles import tiling_summary
    from ..metrics.evaluate import evaluate
    from ..stream.sources import open_source
    from ..weights.format import inference_setup, weights_or_shipped
    from ..weights.verifier_file import chosen_verifier

    weights = weights_or_shipped(args.weights)
    verifier = chosen_verifier(weights, inference_setup(weights), verifier_choice(args))
    detector = Detector.from_weights(weights, args.device, verifier or False)
    img = detector.setup.input_size(args.img)
    apply_threads(args.threads, "stream")
    if args.source is None:
        sources: list = demo_sources()
    else:
        sources = [(int(args.source) if args.source.isdigit() else args.source, args.labels)]
    opened = [(open_source(source), Path(str(source)).stem or "source", labels) for source, labels in sources]
    counts = [min(s.num_frames, args.frames or s.num_frames) for s, _, _ in opened if s.num_frames is not None]
    out = Path(args.out)
    bar = tqdm(total=sum(counts) if len(counts) == len(opened) else None, unit="frame", disable=args.no_progress,
               file=sys.stderr)
    start, runs = time.perf_counter(), []
    with bar:
        for source, name, labels in opened:
            bar.set_description(name)
            runs.append(run_clip(detector, source, name, labels, out, args.img, args.conf, args.frames,
                                 lambda: bar.update(1), args.tile_scale))
    elapsed = time.perf_counter() - start
    tiling = None if (option := tile_option(args.tile_scale, args.img)) is None else tiling_summary(option)
    count = sum(len(r.predictions) for r in runs)
    sheet = contact_sheet(runs, out / "contact_sheet.png")
    clips = {r.name: {"frames": len(r.predictions), "detections": sum(len(p.scores) for p in r.predictions),
                      "video": str(r.video), **(clip_metrics(r) or {})} for r in runs}
    summary = {"weights": str(weights), "verifier": verifier and str(verifier), "frames": count,
               "fps": round(count / max(elapsed, 1e-9), 2), "img_size": img, "conf": args.conf, "clips": clips,
               "contact_sheet": str(sheet)}
    scored = [r for r in runs if r.truths]
    if scored:
        total = evaluate([t for r in scored for t in r.truths], [p for r in scored for p in r.predictions])
        summary.update({"ap50": total.ap50, "precision": total.precision, "recall": total.recall,
                        "targets": total.targets})
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"TransVisDrone-{detector.cfg.scale} T={detector.cfg.num_frames} ({weights.name}) streaming on "
          f"{detector.device}, {run_settings('torch', img, verifier, tiling=tiling)}: {count} frames, "
          f"{summary['fps']} frames/s")
    for name, clip in clips.items():
        scores = (f": AP50 {clip['ap50']:.3f}, precision {clip['precision']:.3f}, recall {clip['recall']:.3f} on "
                  f"{clip['targets']} labelled drone boxes") if "ap50" in clip else ""
        print(f"  {name}: {clip['frames']} frames, {clip['detections']} detections{scores}")
    if scored:
        print(f"  all scored clips (conf >= {args.conf}): AP50 {summary['ap50']:.3f}, precision "
              f"{summary['precision']:.3f}, recall {summary['recall']:.3f}")
    print(f"wrote {', '.join(str(r.video) for r in runs)}, the detections (.jsonl), {sheet} and {out / 'summary.json'}")
    return 0
