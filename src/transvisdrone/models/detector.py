"""TransVisDrone: per-frame CSPDarknet + PAN, a Video-Swin block per level, YOLOv5 head (paper Fig. 2).

`ModelConfig.head = "anchor_free"` swaps the YOLOv5 head for `AnchorFreeHead` (not the paper's)."""

from __future__ import annotations

import torch
from torch import nn

from ..config import ModelConfig
from .anchor_free_head import AnchorFreeHead
from .backbone import CSPDarknet
from .head import DetectHead
from .neck import PAN
from .temporal import TemporalBlock


class TransVisDrone(nn.Module):
    """The clip detector. With `num_frames == 1` it has no temporal blocks and is exactly YOLOv5.

    The forward pass is split in three so that streaming can cache per-frame features:
    `extract` (backbone + neck, per frame), `mix` (temporal blocks, per clip), `head`.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.num_frames = cfg.num_frames
        self.backbone = CSPDarknet(cfg.depth_multiple, cfg.width_multiple)
        self.neck = PAN(self.backbone.channels, cfg.depth_multiple, cfg.p2)
        self.temporal = nn.ModuleList(
            TemporalBlock(c, cfg.num_frames, cfg.temporal) for c in self.neck.out_channels
        ) if cfg.num_frames > 1 else None
        self.head = build_head(cfg, self.neck.out_channels)

    @property
    def strides(self) -> tuple[int, ...]:
        return self.cfg.strides

    def extract(self, frames: torch.Tensor) -> list[torch.Tensor]:
        """Backbone + neck of independent frames: Tensor[N, 3, H, W] -> per level Tensor[N, C_l, H_l, W_l]."""
        return self.neck(self.backbone(frames))

    def mix(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        """Temporal blocks over clips; per level Tensor[B*T, C, H, W] -> same shape (identity at T = 1)."""
        if self.temporal is None:
            return feats
        return [block(x) for block, x in zip(self.temporal, feats, strict=True)]

    def forward(self, clips: torch.Tensor) -> list[torch.Tensor]:
        """Raw head outputs for every frame of every clip.

        Args:
            clips: Tensor[B, T, 3, H, W], RGB in [0, 1], H and W multiples of 32 (of 4 x the
                coarsest stride in general).

        Returns:
            Per level, Tensor[B, T, A, H_l, W_l, K] (raw logits and offsets): with the YOLOv5 head
            A anchors and K = 5 + classes, with the anchor-free head A = 1 and K = 4 * DFL_BINS + classes.
        """
        if clips.dim() != 5 or clips.shape[1] != self.num_frames or clips.shape[2] != 3:
            raise ValueError(f"expected clips of shape [B, {self.num_frames}, 3, H, W], got {list(clips.shape)}")
        b, t = clips.shape[:2]
        stride = max(self.strides)
        if clips.shape[-1] % stride or clips.shape[-2] % stride:
            raise ValueError(f"clip height and width must be multiples of {stride}, got {list(clips.shape[-2:])}")
        outs = self.head(self.mix(self.extract(clips.flatten(0, 1))))  # B*T,... per level
        return [o.view(b, t, *o.shape[1:]) for o in outs]


def build_head(cfg: ModelConfig, in_channels: tuple[int, ...]) -> DetectHead | AnchorFreeHead:
    """The head `cfg.head` names, on levels of `in_channels`."""
    if cfg.head == "anchor_free":
        return AnchorFreeHead(in_channels, cfg.num_classes, cfg.strides)
    return DetectHead(in_channels, cfg.num_classes, cfg.anchors, cfg.strides)


def build_model(cfg: ModelConfig) -> TransVisDrone:
    """A freshly initialised model for `cfg`."""
    return TransVisDrone(cfg)
