"""The `transvisdrone` command line. Each subcommand lives in `transvisdrone.commands.<name>` and
exposes `add_parser(subparsers)` and `run(args) -> int`; this file only wires them together."""

from __future__ import annotations

import argparse
import importlib
import sys

from .errors import TransVisDroneError
from .threads import prefer_passive_wait

#: subcommand name -> module under transvisdrone.commands
COMMANDS: dict[str, str] = {
    "demo": "demo",
    "info": "info",
    "convert-yolov5": "convert",
    "average-weights": "average",
    "train": "train",
    "aot-eval": "aot_eval",
    "synth": "synth",
    "data": "data",
    "val": "val",
    "verifier": "verifier",
    "detect": "detect",
    "export": "export",
    "benchmark": "benchmark",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="transvisdrone", description=__doc__.split("\n")[0])
    from . import __version__

    parser.add_argument("--version", action="version", version=f"transvisdrone {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in COMMANDS.items():
        importlib.import_module(f"transvisdrone.commands.{module}").add_parser(subparsers, name)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the process exit code (0 ok, 1 failure, 2 bad input)."""
    prefer_passive_wait()  # before anything imports PyTorch: see transvisdrone.threads
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (TransVisDroneError, FileNotFoundError) as err:
        print(f"transvisdrone {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"transvisdrone {args.command}: interrupted", file=sys.stderr)
        return 130
