"""`transvisdrone train`: train on a data YAML into a run folder; `--resume RUN` continues a run."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .options import img_size, non_negative_int, positive_float, positive_int, train_device
from .threads_args import add_threads_argument, apply_threads


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="train a detector on a data YAML")
    p.add_argument("--data", help="data YAML (see `transvisdrone data check`)")
    p.add_argument("--model", help="scale n, s, m, l or x (default s)")
    p.add_argument("--frames", type=positive_int, help="clip length T (default 5)")
    p.add_argument("--img", type=img_size, help="square input size, multiple of 32 (default 640)")
    p.add_argument("--epochs", type=positive_int, help="epochs (default 80)")
    p.add_argument("--time", type=positive_float, dest="time_limit_h", metavar="HOURS",
                   help="wall-clock budget: epochs are re-planned to fit it (overrides --epochs)")
    p.add_argument("--batch", type=positive_int, help="clips per step on each process (default 4)")
    p.add_argument("--weights", help="initial weights: transvisdrone .safetensors or YOLOv5 .pt")
    p.add_argument("--config", help="YAML of TrainConfig fields (nested model/data/loss sections)")
    p.add_argument("--device", type=train_device, help="cpu, cuda, 0 or 0,1 (default: CUDA if available)")
    p.add_argument("--workers", type=non_negative_int, help="data workers per process (default 2)")
    p.add_argument("--seed", type=int, help="seed (default 0)")
    p.add_argument("--hard-negatives", metavar="CSV", help="hard-negative list (`transvisdrone data hard-negatives`) "
                   "in place of the config's data.hard_negatives")
    p.add_argument("--out", default="runs/train", help="run folder (default runs/train)")
    p.add_argument("--resume", metavar="RUN", help="continue the run in folder RUN from its last.ckpt, with its "
                   "config and data (only --epochs and --device may be given again)")
    add_threads_argument(p, "batch")
    p.set_defaults(func=run)


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    """Command-line values that were given, as nested TrainConfig keys."""
    out: dict[str, Any] = {}
    for key in ("epochs", "time_limit_h", "batch", "weights", "workers", "seed"):
        if getattr(args, key) is not None:
            out[key] = getattr(args, key)
    if args.model is not None:
        out.setdefault("model", {})["scale"] = args.model
    if args.frames is not None:
        out.setdefault("model", {})["num_frames"] = args.frames
    if args.img is not None:
        out.setdefault("data", {})["img_size"] = args.img
    if args.hard_negatives is not None:
        out.setdefault("data", {})["hard_negatives"] = args.hard_negatives
    return out


def run(args: argparse.Namespace) -> int:
    from ..engine.distributed import cleanup_distributed, setup_distributed
    from ..engine.train_config import load_train_config
    from ..engine.trainer import Trainer
    from ..errors import ConfigError

    apply_threads(args.threads, "batch")
    if not args.resume and not args.data:
        raise ConfigError("--data DATA.yaml is required (or --resume RUN)")
    cfg = None if args.resume else load_train_config(args.config, overrides(args))
    dist = setup_distributed(args.device)
    out = Path(args.resume or args.out)
    try:
        trainer = Trainer(cfg, args.data, out, dist, resume=bool(args.resume), epochs=args.epochs)
        best = trainer.run()
    except KeyboardInterrupt:
        return 130
    finally:
        cleanup_distributed()
    if dist.is_main:
        print(f"done: {best} (best validation AP50), run folder {out}")
    return 0
