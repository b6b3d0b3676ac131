"""`transvisdrone synth OUT_DIR`: write a synthetic Dogfight-format drone dataset with its data YAML."""

from __future__ import annotations

import argparse
import time

from ..data.synthetic_config import DIFFICULTIES, SynthConfig
from .options import positive_float, positive_int


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 320x256, got {text!r}") from None
    return w, h


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(
        name,
        help="write a synthetic drone video dataset (mp4 + txt + data YAML)",
        description=__doc__.split("\n")[0],
    )
    p.add_argument("out_dir", help="output folder (created)")
    p.add_argument("--videos", type=positive_int, default=6, help="number of videos (default 6)")
    p.add_argument("--frames", type=positive_int, default=60, help="frames per video (default 60)")
    p.add_argument("--size", type=_size, default=(320, 256), help="frame size WxH (default 320x256)")
    p.add_argument("--seed", type=int, default=0, help="seed; the same seed writes the same dataset")
    p.add_argument(
        "--difficulty",
        choices=DIFFICULTIES,
        default="normal",
        help="easy | normal | temporal (drones look like static specks; only motion tells them apart)",
    )
    p.add_argument("--fps", type=positive_float, default=30.0, help="frame rate of the files (default 30)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..data.synthetic import write_synthetic

    cfg = SynthConfig(args.videos, args.frames, args.size, args.seed, args.difficulty, args.fps)
    start = time.perf_counter()
    path = write_synthetic(args.out_dir, cfg)
    print(
        f"wrote {cfg.videos} videos of {cfg.frames} frames ({cfg.size[0]}x{cfg.size[1]}, {cfg.difficulty}) "
        f"in {time.perf_counter() - start:.1f} s; data YAML: {path}"
    )
    return 0
