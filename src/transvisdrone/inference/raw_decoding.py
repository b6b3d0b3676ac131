"""How a head's raw output becomes pre-NMS predictions, one decoder per head type.

Both decoders give YOLOv5's inference layout, Tensor[N, P, 5 + C] of `[cx, cy, w, h]` in input
pixels, objectness and class probabilities, so NMS and everything after it are shared. Decoders are
built from a `ModelConfig` alone, as an ONNX export (which has no PyTorch head) needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch

from ..config import ModelConfig
from ..ops import decode, decode_anchor_free
from .flip_tta import mirror_anchor_free_raw, mirror_raw


class RawDecoder(Protocol):
    """Per level raw Tensor[N, A, H_l, W_l, K] -> Tensor[N, P, 5 + C]; `mirror` maps the raw output
    of a mirror image to that of the image (flip test-time augmentation)."""

    def __call__(self, raw_levels: list[torch.Tensor]) -> torch.Tensor: ...

    def mirror(self, raw: torch.Tensor) -> torch.Tensor: ...


@dataclass(frozen=True)
class AnchorDecoder:
    """The YOLOv5 head's outputs (`ops.decode`).

    Attributes:
        anchors: Tensor[levels, A, 2] anchor sizes in input pixels, on the outputs' device.
        strides: Stride per level.
    """

    anchors: torch.Tensor
    strides: tuple[int, ...]

    def __call__(self, raw_levels: list[torch.Tensor]) -> torch.Tensor:
        return decode(raw_levels, self.anchors, self.strides)

    def mirror(self, raw: torch.Tensor) -> torch.Tensor:
        return mirror_raw(raw)


@dataclass(frozen=True)
class AnchorFreeDecoder:
    """The anchor-free head's outputs (`ops.decode_anchor_free`); `strides` per level."""

    strides: tuple[int, ...]

    def __call__(self, raw_levels: list[torch.Tensor]) -> torch.Tensor:
        return decode_anchor_free(raw_levels, self.strides)

    def mirror(self, raw: torch.Tensor) -> torch.Tensor:
        return mirror_anchor_free_raw(raw)


def raw_decoder(cfg: ModelConfig, device: torch.device | str = "cpu") -> AnchorDecoder | AnchorFreeDecoder:
    """The decoder of `cfg.head`, its tensors on `device` (that of the raw outputs)."""
    if cfg.head == "anchor_free":
        return AnchorFreeDecoder(cfg.strides)
    anchors = torch.tensor(cfg.anchors, dtype=torch.float32, device=device).view(len(cfg.anchors), -1, 2)
    return AnchorDecoder(anchors, cfg.strides)
