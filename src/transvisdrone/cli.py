"""The `transvisdrone` command line. Each subcommand lives in `transvisdrone.commands.<name>` and
exposes `add_parser(subparsers, name)` and `run(args) -> int`; this file only wires them together.

Answering `--help` must stay fast: a command module imports only argparse-level things at the top
and leaves PyTorch, OpenCV and the rest to its `run`."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from .errors import TransVisDroneError, one_line
from .threads import prefer_passive_wait

DESCRIPTION = ("Find drones in the video of a flying camera with TransVisDrone, a spatio-temporal transformer "
               "detector: detect and track them in videos, frame folders, cameras and streams; score, train and "
               "export detectors.")
EPILOG = "Run `transvisdrone COMMAND --help` for a command's options. `transvisdrone demo` shows it at work."

#: subcommand name -> module under transvisdrone.commands, in the order `--help` lists them
COMMANDS: dict[str, str] = {
    "demo": "demo",
    "detect": "detect",
    "val": "val",
    "train": "train",
    "synth": "synth",
    "data": "data",
    "verifier": "verifier",
    "recipe": "recipe",
    "export": "export",
    "benchmark": "benchmark",
    "info": "info",
    "convert-yolov5": "convert",
    "average-weights": "average",
    "aot-eval": "aot_eval",
}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, `PROG: error: MESSAGE (see PROG --help)`, exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command (building it imports no heavy module)."""
    from . import __version__

    parser = _Parser(prog="transvisdrone", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"transvisdrone {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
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
        print(f"transvisdrone {args.command}: error: {one_line(str(err), 2000)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"transvisdrone {args.command}: interrupted", file=sys.stderr)
        return 130
