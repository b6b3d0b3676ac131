"""`--threads N`, shared by the commands that run the model."""

from __future__ import annotations

import argparse

from ..threads import apply_threads, default_threads

__all__ = ["add_threads_argument", "apply_threads", "thread_count"]  # apply_threads: for the commands' run

_DEFAULTS = {"stream": "half the cores this process may use, at most 4",
             "batch": "PyTorch's, one per physical core"}


def thread_count(text: str) -> int:
    """argparse type of `--threads`: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def add_threads_argument(p: argparse.ArgumentParser, kind: str) -> None:
    """Add `--threads` to a command's parser; `kind` (`threads.KINDS`) picks the default it states."""
    here = default_threads(kind)
    p.add_argument("--threads", type=thread_count, metavar="N",
                   help=f"CPU threads for PyTorch (default: OMP_NUM_THREADS if set, else {_DEFAULTS[kind]}"
                        + (f": {here} here" if here is not None else "") + ")")
