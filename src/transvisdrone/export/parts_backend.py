"""What every runtime of an ONNX export shares: reading its manifest, and the streaming backend around its parts.

The ring buffer holds each level's features of the last T frames; per new frame the frame part runs
once and the temporal part (temporal blocks + head for the newest frame) over the ring, so
`StreamingDetector` gives the same detections as with the PyTorch model, for the frames whose letterbox
is the export's input (the engine refuses others, `export.onnx`). A runtime (`export.onnx_backend`,
`export.openvino_backend`) only loads the two graphs and runs them on NumPy arrays. The verifier an
export names (copied beside its graphs) runs in PyTorch.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np
import torch

from ..config import ModelConfig, from_dict, is_int
from ..errors import ConfigError, WeightsError, reading
from ..inference.raw_decoding import raw_decoder
from ..json_file import parse_json
from ..stream.caches import Ring
from ..weights.setup import InferenceSetup
from .onnx import FORMAT


def read_manifest(path: str | Path) -> tuple[Path, dict]:
    """(folder, manifest) of an export: the `.onnx.json` file or the folder holding one."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("*.onnx.json"))
        if len(found) != 1:
            raise WeightsError(f"{path}: expected one *.onnx.json export manifest in the folder, found {len(found)}")
        path = found[0]
    if not path.is_file():
        raise WeightsError(f"{path}: export manifest not found (write one with `transvisdrone export`)")
    with reading(path, WeightsError, "export manifest"):
        manifest = parse_json(path.read_text())
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise WeightsError(f"{path}: not a transvisdrone ONNX export manifest")
        _check_manifest(path, manifest)
        from_dict(ModelConfig, manifest["model_config"])
        InferenceSetup(scales=manifest.get("scales"))
    return path.parent, manifest


def _valid_parts(entry: object) -> bool:
    """A set of parts: `files` naming at least the frame and temporal graphs, and a fixed `input_size`."""
    if not isinstance(entry, dict):
        return False
    files, size = entry.get("files"), entry.get("input_size")
    return (isinstance(files, dict) and {"frame", "temporal"} <= set(files)
            and isinstance(size, list) and len(size) == 2 and all(is_int(v, 32, 8192) for v in size))


def _check_manifest(path: Path, manifest: dict) -> None:
    """Refuse entries of the wrong type, and file names that are not plain names in the export's folder.

    `tiles` (absent from manifests written before tile parts, as `scales` is) may be missing or null; `scales`
    are checked as a weights file's (`weights.setup.InferenceSetup`).
    """
    inputs, tiles = manifest.get("inputs"), manifest.get("tiles") or {}
    sets = [manifest, *(tiles.values() if isinstance(tiles, dict) else [])]
    names = [*(n for entry in sets if _valid_parts(entry) for n in entry["files"].values()),
             *([manifest["verifier"]] if manifest.get("verifier") is not None else [])]
    valid = (isinstance(tiles, dict) and all(_valid_parts(entry) for entry in sets)
             and all(isinstance(key, str) and re.fullmatch(r"\d{1,4}x\d{1,4}", key) for key in tiles)
             and isinstance(inputs, dict)
             and isinstance(inputs.get("temporal"), list) and all(isinstance(n, str) for n in inputs["temporal"])
             and manifest.get("dtype") in ("float16", "float32") and isinstance(manifest.get("dynamic_batch"), bool)
             and isinstance(manifest.get("model_config"), dict)
             and all(isinstance(n, str) and n and Path(n).name == n and not n.startswith(".") for n in names))
    if not valid:
        raise WeightsError(f"{path}: not a transvisdrone ONNX export manifest (an entry of the wrong type, or a "
                           f"file name that is not a plain name in its folder)")


class ExportedPartsBackend(ABC):
    """Frame part + temporal part of an ONNX export as a `StreamBackend`; a subclass runs the graphs.

    Args:
        manifest: The export's `.onnx.json` (or its folder).
        stride: Frame step inside a clip.
        tiles: Run the tile parts for tiles of this shape (`WxH`, a key of the manifest's `tiles`; batch dynamic,
            one stream per tile) instead of the whole frame's.

    Attributes:
        folder: The export's folder; files: its graphs by part (`frame`, `temporal`), in that folder.
        input_size: The parts' fixed (height, width) network input.
        verifier_file: The verifier the export names, in its folder, or None.
        np_dtype: The graphs' input dtype (float16 or float32).
        img_size: The export's input size (longer side), the side of its tiles.
        scales: The weights' pixel scale per kind of camera, or None (none recorded).
        tile_shapes: The `WxH` tile shapes the export has parts for.

    The temporal part includes the head, so `mix` returns raw head outputs and `head` passes
    them on; profiles count the head under "temporal".
    """

    def __init__(self, manifest: str | Path, stride: int = 1, tiles: str | None = None) -> None:
        self.folder, info = read_manifest(manifest)
        self.scales, self.tile_shapes = info.get("scales"), sorted(info.get("tiles") or {})
        if tiles is not None and tiles not in self.tile_shapes:
            raise ConfigError(f"{self.folder}: this export has no parts for {tiles} tiles")
        parts = info if tiles is None else info["tiles"][tiles]
        self.files = {part: self.folder / name for part, name in parts["files"].items()}
        self.cfg = from_dict(ModelConfig, info["model_config"])
        self.num_frames, self.strides = self.cfg.num_frames, self.cfg.strides
        self.decoder = raw_decoder(self.cfg)
        self.input_size = tuple(parts["input_size"])
        self.img_size = max(info["input_size"])  # the longer side of the whole frame's letterbox
        named = info.get("verifier")
        self.verifier_file = None if named is None else self.folder / Path(named).name
        if self.verifier_file is not None and not self.verifier_file.is_file():
            raise WeightsError(f"{self.folder}: the verifier this export names, {self.verifier_file.name}, is "
                               f"missing from its folder (export again, or run with --no-verifier)")
        self.np_dtype = np.float16 if info["dtype"] == "float16" else np.float32
        self.dynamic_batch = tiles is not None or info["dynamic_batch"]
        self.device, self.dtype = torch.device("cpu"), torch.float32
        self.level_names = info["inputs"]["temporal"]
        self.rings = [Ring((self.num_frames - 1) * stride + 1, dim=1) for _ in self.level_names]
        self.stride = stride

    @abstractmethod
    def run_frame(self, frames: np.ndarray) -> list[np.ndarray]:
        """The frame part: frames [N, 3, H, W] (`np_dtype`) -> per level features [N, C_l, H_l, W_l]."""

    @abstractmethod
    def run_temporal(self, feed: dict[str, np.ndarray]) -> list[np.ndarray]:
        """The temporal part: {level name: features [B, T, C_l, H_l, W_l]} -> per level raw [B, A, H_l, W_l, K]."""

    def _check_batch(self, n: int) -> None:
        if n > 1 and not self.dynamic_batch:
            raise ConfigError(f"this ONNX export has batch 1; export with --dynamic-batch to run {n} streams")

    def extract(self, frames: torch.Tensor) -> list[torch.Tensor]:
        self._check_batch(frames.shape[0])
        return [torch.from_numpy(o) for o in self.run_frame(frames.numpy().astype(self.np_dtype))]

    def mix(self, feats: list[torch.Tensor], fresh: torch.Tensor) -> list[torch.Tensor]:
        for ring, x in zip(self.rings, feats, strict=True):
            ring.push(x, fresh)
        feed = {name: np.ascontiguousarray(ring.window(self.stride).numpy())
                for name, ring in zip(self.level_names, self.rings, strict=True)}
        return [torch.from_numpy(o).float() for o in self.run_temporal(feed)]

    def head(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        return feats

    def reset(self) -> None:
        for ring in self.rings:
            ring.clear()
