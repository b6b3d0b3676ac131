"""Option types shared by the commands: argparse `type=` functions that refuse a bad value with one line
(exit code 2) while the command line is parsed, before any work starts.

They import nothing heavy: only `--device` with an accelerator asks PyTorch whether it is there.
"""

from __future__ import annotations

import argparse
import math
import re
import sys

#: The coarsest stride of every model: network inputs are multiples of it.
MAX_STRIDE = 32

_DEVICE = re.compile(r"cpu|mps|cuda(:\d+)?")
_TRAIN_DEVICE = re.compile(r"\d+(,\d+)*")


def _number(text: str, kind: type[int] | type[float]) -> int | float:
    try:
        return kind(text)
    except ValueError:
        noun = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {noun}, got {text!r}") from None


def probability(text: str) -> float:
    """A threshold in [0, 1] (confidence, IoU)."""
    value = _number(text, float)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (counts, sizes, strides)."""
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """A number >= 0 (augmentation ranges)."""
    value = _number(text, float)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def positive_float(text: str) -> float:
    """A number > 0 (frame rates, hours)."""
    value = _number(text, float)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def tile_scale(text: str) -> float | str | None:
    """`auto` (the weights' scale for each video's kind of camera), `off` (no tiling) or a scale > 0."""
    if text in ("auto", "off"):
        return None if text == "off" else text
    value = _number(text, float)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be auto, off or a number > 0, got {text}")
    return value


#: `--tile-scale`'s help, shared by the commands that take it.
TILE_SCALE_HELP = ("see frames at S source pixels per input pixel: a frame larger than the input at that scale runs as "
                   "overlapping input-sized tiles, each with its own clip of features, plus the whole frame, merged; "
                   "auto (default): the scale the weights were trained at for the video's kind of camera (grey: "
                   "thermal, colour: visible; the shipped weights: 1 and 2), off: every frame whole (as --img does)")


def img_size(text: str) -> int:
    """A network input size in pixels, rounded up to a multiple of `MAX_STRIDE` with a one-line warning
    (as YOLOv5's `check_img_size`)."""
    value = positive_int(text)
    rounded = -(-value // MAX_STRIDE) * MAX_STRIDE
    if rounded != value:
        print(f"WARNING image size {value} must be a multiple of max stride {MAX_STRIDE}, updating to {rounded}",
              file=sys.stderr)
    return rounded


def frame_size(text: str) -> tuple[int, int]:
    """A frame size `WxH` in pixels (`1920x1080`) -> (width, height)."""
    match = re.fullmatch(r"(\d+)[xX](\d+)", text)
    if not match or min(int(match[1]), int(match[2])) < 1:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (e.g. 1920x1080), got {text!r}")
    return int(match[1]), int(match[2])


def _check_available(name: str) -> None:
    """Refuse an accelerator that this machine's PyTorch cannot use."""
    import torch

    if name == "mps":
        if not torch.backends.mps.is_available():
            raise argparse.ArgumentTypeError("mps is not available on this machine (use --device cpu)")
        return
    if not torch.cuda.is_available():
        raise argparse.ArgumentTypeError(f"{name}: CUDA is not available on this machine (use --device cpu)")
    index = int(name.split(":")[1]) if ":" in name else 0
    if index >= torch.cuda.device_count():
        raise argparse.ArgumentTypeError(f"{name}: this machine has {torch.cuda.device_count()} CUDA device(s)")


def device(text: str) -> str:
    """`cpu`, `cuda`, `cuda:N` or `mps`; an accelerator must be available."""
    if not _DEVICE.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected cpu, cuda, cuda:N or mps, got {text!r}")
    if text != "cpu":
        _check_available(text)
    return text


def train_device(text: str) -> str:
    """As `device`, and also CUDA device ids `0` or `0,1` (training under torchrun)."""
    if _TRAIN_DEVICE.fullmatch(text):
        for index in text.split(","):
            _check_available(f"cuda:{index}")
        return text
    return device(text)
