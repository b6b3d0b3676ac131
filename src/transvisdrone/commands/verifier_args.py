"""`--verifier FILE` and `--no-verifier`, shared by the commands that run the detector."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ConfigError


def add_verifier_arguments(p: argparse.ArgumentParser) -> None:
    """Add `--verifier` and `--no-verifier` to a command's parser."""
    p.add_argument("--verifier", type=Path,
                   help="verifier file (.safetensors) that rescores each detection from crops of the frames "
                        "(default: the verifier shipped with the package, when --weights is left out)")
    p.add_argument("--no-verifier", action="store_true",
                   help="run the detector alone, without the shipped verifier")


def verifier_path(args: argparse.Namespace, shipped_default: bool) -> Path | None:
    """The verifier file the user asked for: `--verifier`, none with `--no-verifier`, else the shipped
    one where `shipped_default` (the shipped detector weights run) and none otherwise."""
    from ..verifier import shipped_verifier

    if args.no_verifier and args.verifier is not None:
        raise ConfigError("--verifier and --no-verifier contradict each other; give one")
    if args.no_verifier:
        return None
    if args.verifier is not None:
        return Path(args.verifier)
    return shipped_verifier() if shipped_default else None
