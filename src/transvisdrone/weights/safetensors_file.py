"""Reading this package's safetensors files (detector weights, verifiers) safely and with clear errors.

A file is checked in three steps before any tensor is allocated: the header is read (the
safetensors library refuses headers over 100 MB, offsets beyond the file and tensors whose bytes do
not match their shape), the config in its metadata is parsed within `json_file.parse_json`'s bounds
and validated, and the module that config describes is built on the `meta` device (no memory) so
its tensor names and shapes can be compared with the header's. Only a file that matches is loaded,
so memory stays within the file's own size.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import load_file

from ..errors import WeightsError, one_line, reading


def read_header(path: str | Path, kind: str) -> tuple[dict[str, str], dict[str, tuple[int, ...]]]:
    """(metadata, tensor name -> shape) of a safetensors file, without reading its tensor data.

    `kind` names the file in errors ("weights file", "verifier file").

    Raises:
        WeightsError: A missing file, or one that is not safetensors (truncated, junk, a pickle).
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: {kind} not found")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            shapes = {name: tuple(f.get_slice(name).get_shape()) for name in f.keys()}
    except Exception as err:  # noqa: BLE001 - the header's boundary: whatever the library raises
        hint = " (a pickled PyTorch/YOLOv5 checkpoint? convert it with `transvisdrone convert-yolov5`)" \
            if _looks_like_zip_or_pickle(path) else ""
        raise WeightsError(f"{path}: not a readable safetensors file{hint}: {one_line(str(err))}") from None
    return meta, shapes


def _looks_like_zip_or_pickle(path: Path) -> bool:
    with open(path, "rb") as f:
        head = f.read(2)
    return head in (b"PK", b"\x80\x02", b"\x80\x04", b"\x80\x05")


def meta_shapes(build: Callable[[], torch.nn.Module]) -> dict[str, tuple[int, ...]]:
    """Tensor name -> shape of the module `build()` makes, built on the `meta` device (no memory)."""
    with torch.device("meta"):
        return {name: tuple(t.shape) for name, t in build().state_dict().items()}


def check_shapes(path: str | Path, expected: dict[str, tuple[int, ...]], found: dict[str, tuple[int, ...]]) -> None:
    """Refuse `found` tensor shapes unless they equal `expected` name for name."""
    missing = sorted(set(expected) - set(found))
    unexpected = sorted(set(found) - set(expected))
    wrong = [f"{k} {found[k]} (config: {expected[k]})" for k in sorted(set(expected) & set(found))
             if found[k] != expected[k]]
    if missing or unexpected or wrong:
        parts = [f"{label} {', '.join(names[:3])}{' ...' if len(names) > 3 else ''}"
                 for label, names in (("missing", missing), ("unexpected", unexpected), ("wrong shape", wrong))
                 if names]
        raise WeightsError(f"{path}: tensors do not match the stored config: {'; '.join(parts)}")


def load_tensors(path: str | Path, device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """All tensors of a safetensors file whose header has been checked."""
    with reading(path, WeightsError, "tensor data"):
        return load_file(str(path), device=str(device))
