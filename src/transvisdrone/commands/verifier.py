"""`transvisdrone verifier harvest|train|power`: train a verifier (a second look at every detection,
from crops of the frames themselves) on a detector's own detections of a labelled split, and set how
hard its probability weighs in the fused score."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..data.config import default_cache_dir
from ..errors import ConfigError
from .options import device, img_size, non_negative_float, non_negative_int, positive_int, probability
from .threads_args import add_threads_argument, apply_threads


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="train a verifier that rescores a detector's detections",
                              description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="verifier_command", metavar="ACTION", required=True)
    harvest = sub.add_parser("harvest", help="crop clips of a detector's detections and of the labelled boxes")
    harvest.add_argument("--weights", type=Path, help="detector weights (default: the shipped ones)")
    harvest.add_argument("--data", type=Path, required=True, help="data YAML")
    harvest.add_argument("--split", default="train", help="split to harvest (default train)")
    harvest.add_argument("--every", type=positive_int, default=15, help="every k-th labelled frame (default 15)")
    harvest.add_argument("--copies", type=non_negative_int, default=2,
                         help="jittered copies of each labelled box (default 2)")
    harvest.add_argument("--conf", type=probability, default=0.05, help="keep detections scoring at least this")
    harvest.add_argument("--img", type=img_size, help="detector input size (default: the size it was trained at)")
    harvest.add_argument("--frames", type=positive_int, default=5, help="frames per crop clip (default 5)")
    harvest.add_argument("--cache-dir", default=None,
                         help="decoded-frame cache folder (default: decode the videos, so crops keep full detail)")
    harvest.add_argument("--cache-max-side", type=positive_int, help="with --cache-dir: the cache's frame size")
    harvest.add_argument("--device", type=device, default="cpu", help="cpu, cuda, cuda:N or mps (default cpu)")
    harvest.add_argument("--out", type=Path, default=Path("runs/verifier/crops.npz"), help="crop set (.npz)")
    train = sub.add_parser("train", help="fit a verifier on a crop set")
    train.add_argument("crops", type=Path, help="crop set written by `verifier harvest`")
    train.add_argument("--frames", type=positive_int, default=5,
                       help="frames per crop clip, at most the harvested (default 5)")
    train.add_argument("--epochs", type=positive_int, default=10)
    train.add_argument("--batch", type=positive_int, default=128)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--invert", type=probability, default=0.0,
                       help="share of grey (thermal) crop clips inverted, the other polarity (default 0)")
    train.add_argument("--gamma", type=non_negative_float, default=0.0,
                       help="tone-curve augmentation x -> x ** g, log2 g uniform in +-GAMMA (default 0: off)")
    train.add_argument("--out", type=Path, default=Path("runs/verifier/verifier.safetensors"),
                       help="verifier file (.safetensors)")
    train.add_argument("--power", type=non_negative_float, default=1.0,
                       help="fused score = detector score * verifier probability ** POWER (default 1)")
    power = sub.add_parser("power", help="copy a verifier file with another power of its probability in the "
                           "fused score (higher: fewer false alarms, lower recall)")
    power.add_argument("verifier", type=Path, help="verifier file (.safetensors)")
    power.add_argument("power", type=non_negative_float,
                       help="fused score = detector score * verifier probability ** POWER")
    power.add_argument("--out", type=Path, required=True, help="the new verifier file (.safetensors)")
    for action in (harvest, train):
        action.add_argument("--no-progress", action="store_true", help="no progress bar")
        add_threads_argument(action, "batch")
    p.set_defaults(func=run)


def _harvest(args: argparse.Namespace) -> None:
    from ..api import Detector
    from ..data.dataset_yaml import load_dataset_spec
    from ..data.sources import load_split
    from ..engine.sharding import process_device
    from ..engine.shared_runs import harvest_shared
    from ..engine.verifier_training import save_crops
    from ..models.verifier import VerifierConfig
    detector = Detector.from_weights(args.weights, process_device(args.device), verifier=False)
    spec = load_dataset_spec(args.data)
    if args.split not in spec.splits:
        raise ConfigError(f"{args.data}: no split {args.split!r}; it has {', '.join(spec.splits) or 'none'}")
    cache = args.cache_dir if args.cache_dir is not None else (default_cache_dir() if args.cache_max_side else None)
    videos = load_split(spec, args.split, cache, cache_max_side=args.cache_max_side)
    crops = harvest_shared(detector, videos, VerifierConfig(num_frames=args.frames), args.every, args.copies,
                           args.conf, detector.setup.input_size(args.img), args.out, vars(args), not args.no_progress)
    if crops is None:  # a torchrun process other than rank 0: its videos are done, rank 0 writes the set
        return
    save_crops(args.out, crops)
    detections = int((crops.scores >= 0).sum())
    print(f"{len(crops.labels)} crop clips ({int(crops.labels.sum())} drone, {int((~crops.labels).sum())} not; "
          f"{detections} of them detections) from {len(videos)} videos: {args.out}")


def _train(args: argparse.Namespace) -> None:
    from ..engine.verifier_training import fit_verifier, load_crops
    from ..models.verifier import VerifierConfig
    from ..weights.verifier_file import save_verifier

    crops = load_crops(args.crops)
    begin = time.perf_counter()
    model = fit_verifier(crops, VerifierConfig(num_frames=args.frames, power=args.power), args.epochs, args.batch,
                         seed=args.seed, progress=not args.no_progress, invert=args.invert, gamma=args.gamma)
    minutes = (time.perf_counter() - begin) / 60
    save_verifier(model, args.out, {"crops": str(len(crops.labels)), "epochs": str(args.epochs),
                                    "train_minutes": f"{minutes:.1f}", "crop_set": str(args.crops),
                                    "invert": str(args.invert), "gamma": str(args.gamma)})
    print(f"verifier fitted on {len(crops.labels)} crop clips in {minutes:.1f} minutes: {args.out}")


def _power(args: argparse.Namespace) -> None:
    from ..weights.verifier_file import copy_verifier
    before = copy_verifier(args.verifier, args.out, power=args.power).power
    print(f"{args.out}: {args.verifier} with power {args.power:g} (was {before:g})")


def run(args: argparse.Namespace) -> int:
    if args.verifier_command == "power":
        _power(args)
        return 0
    apply_threads(args.threads, "batch")
    if args.verifier_command == "harvest":
        _harvest(args)
    else:
        _train(args)
    return 0
