"""`transvisdrone demo`: a shipped detector, streaming over a generated aerial clip (scored against its
known boxes; the synthetic-domain weights) or over your video (the real-video weights), writing an
annotated mp4, the detections and a summary."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from .threads_args import add_threads_argument, apply_threads
from .verifier_args import add_verifier_arguments, verifier_path


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="run the shipped detector on a generated clip (or --source VIDEO)")
    p.add_argument("--source", help="a video file, frame folder or camera index (default: a generated clip)")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--weights", help="weights file (default: the shipped real-video weights; on the generated "
                                     "clip, the shipped synthetic-domain weights)")
    p.add_argument("--img", type=int, help="input size (default: the size the weights were trained at; each "
                   "frame's own size for weights trained on native windows)")
    p.add_argument("--conf", type=float, default=0.25, help="score threshold (default 0.25)")
    p.add_argument("--frames", type=int, default=90, help="length of the generated clip (default 90)")
    p.add_argument("--seed", type=int, default=2026, help="seed of the generated clip")
    p.add_argument("--device", default="cpu")
    add_verifier_arguments(p)
    add_threads_argument(p, "stream")
    p.set_defaults(func=run)


def generated_clip(frames: int, seed: int):
    """A synthetic aerial clip (easy difficulty, 320x256): (BGR frames, per-frame drone boxes xyxy px)."""
    from ..data.synthetic import SynthConfig, SyntheticVideo

    video = SyntheticVideo(SynthConfig(videos=1, frames=frames, size=(320, 256), seed=seed, difficulty="easy"), 0)
    rendered = [video.render(t) for t in range(frames)]
    return [image for image, _ in rendered], [boxes for _, boxes in rendered]


def run(args: argparse.Namespace) -> int:
    from ..api import Detector
    from ..metrics import FramePredictions, FrameTruth, evaluate
    from ..outputs import AnnotatedVideo, open_writer
    from ..weights import default_img_size, shipped_weights, synthetic_demo_weights

    apply_threads(args.threads, "stream")
    # The real-video weights do not know the generated clip's rendered drones (out of their domain),
    # so the generated clip runs the weights trained on such clips.
    # The shipped verifier was trained on the real-video weights' detections, so it goes with them only.
    weights = args.weights or (synthetic_demo_weights() if args.source is None else shipped_weights())
    verifier = verifier_path(args, shipped_default=args.weights is None and args.source is not None)
    detector = Detector.from_weights(weights, args.device, verifier)
    img = args.img or default_img_size(weights)
    truth_boxes = None
    if args.source is None:
        source, truth_boxes = generated_clip(args.frames, args.seed)
    else:
        source = int(args.source) if args.source.isdigit() else args.source
    out = Path(args.out)
    name = "generated" if args.source is None else Path(str(args.source)).stem or "source"
    video = AnnotatedVideo(out / f"{name}.mp4", 30.0, detector.cfg.names)
    writer = open_writer("jsonl", out, name, detector.cfg.names)
    predictions, start, count = [], time.perf_counter(), 0
    try:
        for result in detector.stream(source, img_size=img, conf=args.conf, track=True):
            video.write(result)
            writer.write(result)
            det = result.detections
            predictions.append(FramePredictions(name, result.index, det.boxes_xyxy, det.scores, det.classes))
            count += 1
    finally:
        video.close()
        writer.close()
    elapsed = time.perf_counter() - start
    summary = {"weights": str(weights), "verifier": verifier and str(verifier),
               "source": args.source or "generated clip", "frames": count,
               "fps": round(count / max(elapsed, 1e-9), 2), "img_size": img, "conf": args.conf,
               "detections": sum(len(p.scores) for p in predictions), "video": str(video.path)}
    if truth_boxes is not None:
        truths = [FrameTruth(name, i, b, [0] * len(b)) for i, b in enumerate(truth_boxes)]
        metrics = evaluate(truths, predictions)
        summary.update({"ap50": metrics.ap50, "precision": metrics.precision, "recall": metrics.recall,
                        "targets": metrics.targets})
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    size = f"{img} px" if img else "each frame's own resolution"
    checked = f"; verified by {verifier}" if verifier else ""
    print(f"TransVisDrone-{detector.cfg.scale} T={detector.cfg.num_frames} ({weights}{checked}) streaming at {size} on "
          f"{detector.device}: {count} frames, {summary['fps']} frames/s, {summary['detections']} detections")
    if truth_boxes is not None:
        print(f"scored against the clip's {summary['targets']} known drone boxes (conf >= {args.conf}): AP50 "
              f"{summary['ap50']:.3f}, precision {summary['precision']:.3f}, recall {summary['recall']:.3f}")
    print(f"wrote {video.path}, {out / (name + '.jsonl')}, {out / 'summary.json'}")
    return 0
