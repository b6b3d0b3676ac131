"""`transvisdrone data check|show|bench DATA.yaml`: validate a dataset and print its statistics,
draw a frame's boxes (or a clip's augmented frames) to a PNG, or time the clip loader;
`transvisdrone data hard-negatives PREDICTIONS.json`: list the drone-free frames a detector fired on."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from ..data.config import default_cache_dir
from ..data.dataset_yaml import SPLITS
from .options import img_size, non_negative_int, positive_int, probability

if TYPE_CHECKING:
    from ..data.video import Video

_COLUMNS = (
    "videos",
    "frames",
    "labelled_frames",
    "negative_frames",
    "unlabelled_frames",
    "boxes",
    "clipped_boxes",
)


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(
        name, help="check a data YAML, draw its boxes, time its loader or list hard negatives",
        description=__doc__.split("\n")[0]
    )
    sub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)
    check = sub.add_parser("check", help="validate every file and print per-split statistics")
    check.add_argument("data", help="data YAML")
    check.add_argument("--json", action="store_true", help="print the statistics as JSON")
    show = sub.add_parser(
        "show", help="write a PNG of a frame with its boxes, or of a clip's augmented frames"
    )
    show.add_argument("data", help="data YAML")
    show.add_argument("--video", required=True, help="video name (e.g. ir/IR_DRONE_001) or file stem")
    show.add_argument("--frame", type=non_negative_int, required=True, help="0-based frame index")
    show.add_argument(
        "--split", choices=SPLITS, help="split to look in (default: the first holding the video)"
    )
    show.add_argument(
        "--clip", action="store_true", help="draw the clip ending at the frame, augmented for training"
    )
    show.add_argument("--num-frames", type=positive_int, default=5, help="clip length T (default 5)")
    show.add_argument("--img-size", type=img_size, default=640, help="input size of the clip frames (default 640)")
    show.add_argument(
        "--no-augment", action="store_true", help="with --clip: letterbox only, as in evaluation"
    )
    show.add_argument("--seed", type=int, default=0, help="seed of the augmentation draw")
    show.add_argument("--out", help="output PNG (default NAME_FRAME.png in the current folder)")
    bench = sub.add_parser("bench", help="time the clip loader (clips/s) on a split")
    bench.add_argument("data", help="data YAML")
    bench.add_argument("--split", choices=SPLITS, default="train", help="split (default train)")
    bench.add_argument(
        "--eval", action="store_true", help="evaluation walk (letterbox only) instead of training"
    )
    bench.add_argument("--num-frames", type=positive_int, default=5, help="clip length T (default 5)")
    bench.add_argument("--img-size", type=img_size, default=640, help="input size (default 640)")
    bench.add_argument("--workers", type=non_negative_int, default=2, help="loader worker processes (default 2)")
    bench.add_argument("--batch", type=positive_int, default=4, help="clips per batch (default 4)")
    bench.add_argument("--batches", type=positive_int, default=25, help="batches timed after 2 warm-up batches")
    bench.add_argument("--json", action="store_true", help="print the result as JSON")
    hard = sub.add_parser(
        "hard-negatives", help="list the target-free frames of a predictions file that a detector fired on, "
        "for training's data.hard_negatives"
    )
    hard.add_argument("predictions", help="predictions.json written by `transvisdrone val` (e.g. --split train)")
    hard.add_argument("--conf", type=probability, default=0.1, help="a frame is hard if a detection scores at least "
                      "this (default 0.1)")
    hard.add_argument("--radius", type=non_negative_int, default=0,
                      help="also list the frames within this many frames of each hard frame (default 0)")
    hard.add_argument("--out", default="hard_negatives.csv", help="output CSV (default hard_negatives.csv)")
    for q in (check, show, bench):
        q.add_argument("--cache-dir", default=default_cache_dir(), help="decoded-frame cache folder")
        q.add_argument("--cache-max-side", type=positive_int, help="decode frames shrunk to this longer side, as "
                       "training's data.cache_max_side does (reuses its cache; default: full size)")
    p.set_defaults(func=run)


def _table(stats: dict[str, dict]) -> str:
    from ..data.inspection import SIZE_BINS

    head = ["split", *(c.replace("_frames", "").replace("_boxes", "") for c in _COLUMNS), *SIZE_BINS]
    rows = [head] + [
        [split, *(str(s[c]) for c in _COLUMNS), *(str(s["box_sizes"][b]) for b in SIZE_BINS)]
        for split, s in stats.items()
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines + ["(labelled = frames with at least one box; box sizes by the longer side, px)"])


def _check(args: argparse.Namespace) -> int:
    from ..data.dataset_yaml import load_dataset_spec
    from ..data.inspection import missing_frames, split_stats
    from ..data.issues import Issues
    from ..data.sources import load_split

    spec = load_dataset_spec(args.data)
    issues = Issues("skip")  # report every problem, not only the first
    stats = {}
    for split, entries in spec.splits.items():
        if entries:
            videos = load_split(spec, split, args.cache_dir, issues, args.cache_max_side)
            issues.messages += missing_frames(videos)
            stats[split] = split_stats(videos)
    if args.json:
        print(json.dumps({"splits": stats, "problems": issues.messages}, indent=2))
    else:
        print(_table(stats))
        for message in issues.messages:
            print(f"problem: {message}")
    return 1 if issues.messages else 0


def _find(args: argparse.Namespace) -> tuple[Video, list[Video]]:
    from ..data.dataset_yaml import load_dataset_spec
    from ..data.sources import load_split
    from ..errors import DataError

    spec = load_dataset_spec(args.data)
    for split in [args.split] if args.split else [s for s in SPLITS if spec.splits[s]]:
        videos = load_split(spec, split, args.cache_dir, cache_max_side=args.cache_max_side)
        for video in videos:
            if args.video in (video.name, Path(video.name).name):
                return video, videos
    raise DataError(f"{args.data}: no video {args.video!r} in split(s) {args.split or ', '.join(SPLITS)}")


def _show(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from ..data.config import DataConfig
    from ..data.dataset import ClipDataset
    from ..data.inspection import render_clip, render_frame
    from ..errors import ConfigError, DataError

    video, videos = _find(args)
    if not 0 <= args.frame < video.num_frames:
        raise DataError(
            f"{video.name}: frame {args.frame} is beyond the video ({video.num_frames} frames, 0-based)"
        )
    if args.clip:
        cfg = DataConfig(
            img_size=args.img_size, cache_dir=args.cache_dir, seed=args.seed, cache_max_side=args.cache_max_side,
        )
        dataset = ClipDataset(videos, cfg, train=not args.no_augment, num_frames=args.num_frames)
        rng = None if args.no_augment else np.random.default_rng([args.seed, 0, args.frame])
        image = render_clip(dataset.clip_at(videos.index(video), args.frame, rng))
    else:
        image = render_frame(video, args.frame)
    out = Path(args.out or f"{Path(video.name).name}_{args.frame}.png")
    if not cv2.imwrite(str(out), image):
        raise ConfigError(f"{out}: cannot write PNG")
    print(
        f"wrote {out} ({image.shape[1]}x{image.shape[0]}; {len(video.boxes(args.frame)[0])} box(es) in frame "
        f"{args.frame} of {video.name})"
    )
    return 0


def _bench(args: argparse.Namespace) -> int:
    from ..data.config import DataConfig
    from ..data.dataset import build_dataset, build_loader
    from ..data.inspection import loader_throughput

    cfg = DataConfig(img_size=args.img_size, cache_dir=args.cache_dir, cache_max_side=args.cache_max_side)
    dataset = build_dataset(args.data, args.split, cfg, train=not args.eval, num_frames=args.num_frames)
    result = loader_throughput(build_loader(dataset, args.batch, args.workers, shuffle=True), args.batches)
    result.update(
        split=args.split,
        train=not args.eval,
        num_frames=args.num_frames,
        img_size=args.img_size,
        workers=args.workers,
        batch=args.batch,
    )
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        mode = "eval" if args.eval else "train (augmented)"
        print(
            f"{result['clips_per_s']:.1f} clips/s ({mode}, T={args.num_frames}, {args.img_size} px, "
            f"{args.workers} workers, batch {args.batch}; "
            f"{result['clips']} clips in {result['seconds']:.1f} s)"
        )
    return 0


def _hard_negatives(args: argparse.Namespace) -> int:
    from ..data.hard_negatives import mine_hard_negatives, with_neighbours, write_hard_negatives
    from ..metrics.predictions_file import read_predictions_file

    predictions = read_predictions_file(args.predictions)
    hard = mine_hard_negatives(predictions, args.conf)
    rows = with_neighbours(hard, args.radius)
    negatives = sum(1 for t in predictions.truths if not len(t.boxes_xyxy))
    out = write_hard_negatives(args.out, rows)
    print(f"{len(hard)} of {negatives} target-free scored frames have a detection at confidence >= {args.conf}; "
          f"wrote {len(rows)} frames (radius {args.radius}) to {out}")
    return 0


def run(args: argparse.Namespace) -> int:
    actions = {"check": _check, "show": _show, "bench": _bench, "hard-negatives": _hard_negatives}
    return actions[args.data_command](args)
