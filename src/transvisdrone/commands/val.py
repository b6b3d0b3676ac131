"""`transvisdrone val`: evaluate a detector on a split with the field's protocols."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..data.config import default_cache_dir
from ..errors import ConfigError
from .options import TILE_SCALE_HELP, device, img_size, positive_int, probability, tile_scale
from .run_summary import run_settings
from .threads_args import add_threads_argument, apply_threads
from .verifier_args import add_verifier_arguments, verifier_choice

if TYPE_CHECKING:
    from ..metrics.frames import FramePredictions, FrameTruth


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="evaluate a detector on a split (AP, P/R/F1, FPPI, encounters)",
                              description="Run the detector over every video of a split, one causal clip per "
                                          "scored frame, and score it (or re-score a predictions.json).")
    p.add_argument("--weights", type=Path,
                   help="weights file (.safetensors; default: the weights shipped with the package)")
    p.add_argument("--data", type=Path, help="data YAML")
    p.add_argument("--split", default="test", help="split to evaluate (default test)")
    p.add_argument("--img", type=img_size,
                   help="longer side of the network input (default: the size the weights were trained at; "
                        "each video's own size for weights trained on native windows)")
    p.add_argument("--tile-scale", type=tile_scale, default="auto", metavar="S", help=TILE_SCALE_HELP)
    p.add_argument("--every", type=positive_int, default=4,
                   help="score every k-th frame of interest (default 4, the Dogfight protocol)")
    p.add_argument("--conf", type=probability, default=0.001, help="score threshold before NMS (default 0.001)")
    p.add_argument("--iou", type=probability, default=0.6, help="NMS IoU threshold (default 0.6)")
    p.add_argument("--classes", nargs="+",
                   help="score only these classes of the model, by name or index (e.g. drone)")
    p.add_argument("--batch", type=positive_int, default=8, help="frames per backbone batch (default 8)")
    p.add_argument("--augment", action="store_true",
                   help="horizontal-flip test-time augmentation (each frame and its mirror; twice the compute)")
    add_verifier_arguments(p)
    p.add_argument("--device", type=device, default="cpu", help="cpu, cuda, cuda:N or mps (default cpu)")
    p.add_argument("--cache-dir", default=default_cache_dir(), help="decoded-frame cache folder")
    p.add_argument("--cache-max-side", type=positive_int,
                   help="decode frames shrunk to this longer side, as training's data.cache_max_side does (reuses "
                        "its cache; scores stay in source pixels; default: full size)")
    p.add_argument("--no-cache", action="store_true",
                   help="decode the video files as their frames are read and write no cache (a full-size cache of "
                        "a split can take tens of GB)")
    p.add_argument("--out", type=Path, default=Path("runs/val"), help="output folder (default runs/val)")
    p.add_argument("--json-out", type=Path, help="also write metrics.json's contents to this file")
    p.add_argument("--predictions", type=Path,
                   help="re-score this predictions.json instead of running a model")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_threads_argument(p, "batch")
    p.set_defaults(func=run)


def _evaluate(args: argparse.Namespace
              ) -> tuple[list[FrameTruth], list[FramePredictions], dict[str, float], dict[str, object]] | None:
    """Run the model over the split: (truths, predictions, fps per video, timing dict); None in a torchrun
    process other than rank 0 (its videos done, rank 0 reports)."""
    from ..api import Detector
    from ..data.dataset_yaml import load_dataset_spec
    from ..data.sources import load_split
    from ..engine.evaluation import eval_settings
    from ..engine.sharding import process_device
    from ..engine.shared_runs import evaluate_shared
    from ..inference.scale_choice import tile_option
    from ..inference.tiles import tiling_summary
    from ..metrics.predictions_file import write_predictions_file
    from ..weights.format import inference_setup, weights_or_shipped
    from ..weights.verifier_file import chosen_verifier

    if args.data is None:
        raise ConfigError("val needs --data (or --predictions FILE to re-score)")
    if args.no_cache and args.cache_max_side:
        raise ConfigError("--no-cache decodes full-size frames; it cannot be combined with --cache-max-side")
    if args.tile_scale not in (None, "auto") and args.cache_max_side:
        raise ConfigError("--tile-scale sees frames at their own pixels; --cache-max-side would shrink them first")
    args.weights = weights_or_shipped(args.weights)
    spec = load_dataset_spec(args.data)
    if args.split not in spec.splits:
        raise ConfigError(f"{args.data}: no split {args.split!r}; it has {', '.join(spec.splits) or 'none'}")
    verifier = chosen_verifier(args.weights, inference_setup(args.weights), verifier_choice(args))
    detector = Detector.from_weights(args.weights, process_device(args.device), verifier or False)
    tiling = tile_option(args.tile_scale, args.img)
    args.img = detector.setup.input_size(args.img)
    cache_dir = None if args.no_cache else args.cache_dir
    videos = load_split(spec, args.split, cache_dir, cache_max_side=args.cache_max_side)
    if tiling is None or (tiling == "auto" and not detector.setup.scales):
        _warn_scale(videos, args.img)
    settings = eval_settings(img_size=args.img, conf=args.conf, iou=args.iou, batch_size=args.batch,
                            classes=detector.cfg.class_indices(args.classes), augment=args.augment,
                            tile_scale=tiling)
    result = evaluate_shared(detector, videos, args.every, settings, args.out, vars(args), not args.no_progress)
    if result is None:
        return None
    write_predictions_file(args.out / "predictions.json", result.truths, result.predictions, result.fps)
    timing = {"fps": result.scored_per_second, "fps_processed": result.processed_per_second,
              "seconds": result.seconds, "frames_processed": result.frames_processed,
              "unlabelled_skipped": result.unlabelled_skipped, "videos": len(videos),
              "settings": {"weights": str(args.weights), "verifier": verifier and str(verifier),
                           "data": str(args.data), "split": args.split,
                           "every": args.every, "img": args.img, "conf": args.conf, "iou": args.iou,
                           "augment": args.augment, "tile_scale": tiling,
                           "num_frames": detector.cfg.num_frames,
                           "device": str(detector.device)},
              "ran": run_settings("torch", args.img, verifier,
                                  tiling=None if tiling is None else tiling_summary(tiling))}
    return result.truths, result.predictions, result.fps, timing


def _warn_scale(videos: list, img: int | None) -> None:
    """Say once, on stderr, when frames are far larger than the input (`inference.scale_check`)."""
    from ..inference.scale_check import scale_warning

    warned = [(v, w) for v in videos if (w := scale_warning(v.frame_size, img, v.name))]
    if warned:
        more = f" ({len(warned) - 1} more of the {len(videos)} videos alike)" if len(warned) > 1 else ""
        print(warned[0][1] + more, file=sys.stderr)


def _airborne(args: argparse.Namespace, predictions: list[FramePredictions], conf: float | None
              ) -> dict[str, object] | None:
    """AOT results file and challenge metrics when the data YAML is of format aot, else None."""
    from ..airborne.evaluation import evaluate_aot
    from ..data.dataset_yaml import load_dataset_spec
    from ..metrics.report import format_value

    if args.data is None:
        return None
    spec = load_dataset_spec(args.data)
    if spec.format != "aot":
        return None
    report = evaluate_aot(spec, predictions, args.out, conf, args.every if args.predictions is None else None)
    print(f"AOT at min score {report['min_score']:g}: FPPI {format_value(report['fppi'])}, "
          f"HFAR {format_value(report['hfar'], 2)}, AFDR {format_value(report['afdr'])}, "
          f"EDR {format_value(report['edr'])}; track ids: {report['track_ids']}")
    return report


def run(args: argparse.Namespace) -> int:
    from ..metrics.curves import save_curves
    from ..metrics.predictions_file import read_predictions_file
    from ..metrics.report import build_report, format_table

    apply_threads(args.threads, "batch")
    if args.predictions is not None:
        contents = read_predictions_file(args.predictions)
        truths, predictions, fps = contents.truths, contents.predictions, contents.fps
        timing = {"fps": None, "fps_processed": None, "settings": {"predictions": str(args.predictions)}}
    else:
        evaluated = _evaluate(args)
        if evaluated is None:
            return 0
        truths, predictions, fps, timing = evaluated
    metrics, report = build_report(truths, predictions, fps)
    ran = timing.pop("ran", None)
    report.update(timing)
    print(format_table(report))
    if ran is not None:
        print(f"  ran: {ran}")
    airborne = _airborne(args, predictions, metrics.conf_best_f1)
    if airborne is not None:
        report["airborne"] = airborne
    args.out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(report, indent=1) + "\n"
    (args.out / "metrics.json").write_text(text, encoding="utf-8")
    if args.json_out is not None:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(text, encoding="utf-8")
    save_curves(metrics, args.out)
    print(f"results written to {args.out}")
    return 0
