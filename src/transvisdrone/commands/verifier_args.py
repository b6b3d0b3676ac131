"""`--verifier FILE` and `--no-verifier`, shared by the commands that run the detector."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ConfigError


def add_verifier_arguments(p: argparse.ArgumentParser) -> None:
    """Add `--verifier` and `--no-verifier` to a command's parser."""
    p.add_argument("--verifier", type=Path,
                   help="verifier file (.safetensors) that rescores each detection from crops of the frames "
                        "(default: the one the weights name, as the shipped weights name theirs)")
    p.add_argument("--no-verifier", action="store_true",
                   help="run the detector alone, without the verifier its weights name")


def verifier_choice(args: argparse.Namespace) -> Path | bool:
    """The verifier the user asked for, as `Detector.from_weights` takes it: `--verifier FILE`, False
    with `--no-verifier`, else True (the one the weights name, if any)."""
    if args.no_verifier and args.verifier is not None:
        raise ConfigError("--verifier and --no-verifier contradict each other; give one")
    if args.no_verifier:
        return False
    return Path(args.verifier) if args.verifier is not None else True
