"""Anchor-free decoupled head: per level a 1x1 stem, then separate class and box branches of two 3x3
convs each (YOLOX, Ge et al. 2021, Sec. 2.1), one prediction per cell. The box branch gives a
distribution over `DFL_BINS` distances for each side of the box (GFL, Li et al. 2020, Sec. 3.3);
there is no objectness: the class scores are trained against the task-aligned metric (TOOD, Feng et
al. 2021), which folds localisation quality into them. `ops.decode_anchor_free` decodes the output.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from ..ops import DFL_BINS
from .blocks import Conv


def _branch(channels: int) -> nn.Sequential:
    return nn.Sequential(Conv(channels, channels, 3), Conv(channels, channels, 3))


class AnchorFreeHead(nn.Module):
    """Raw anchor-free predictions per level.

    Args:
        in_channels: Channels of each level, finest first; the branches run at the finest level's width.
        num_classes: Number of classes.
        strides: Stride of each level in input pixels.
    """

    def __init__(self, in_channels: tuple[int, ...], num_classes: int, strides: tuple[int, ...]) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.num_outputs = 4 * DFL_BINS + num_classes
        self.strides = strides
        hidden = in_channels[0]
        self.stems = nn.ModuleList(Conv(c, hidden, 1) for c in in_channels)
        self.box_convs = nn.ModuleList(_branch(hidden) for _ in in_channels)
        self.cls_convs = nn.ModuleList(_branch(hidden) for _ in in_channels)
        self.box_preds = nn.ModuleList(nn.Conv2d(hidden, 4 * DFL_BINS, 1) for _ in in_channels)
        self.cls_preds = nn.ModuleList(nn.Conv2d(hidden, num_classes, 1) for _ in in_channels)
        self.initialize_biases()

    def initialize_biases(self) -> None:
        """Uniform distance distributions, and class probabilities at the prior of YOLOv5's objectness
        (about 8 objects per 640 px image, spread over the level's cells), shared among the classes."""
        with torch.no_grad():
            for box, cls, stride in zip(self.box_preds, self.cls_preds, self.strides, strict=True):
                box.bias.zero_()
                prior = 8 / (640 / stride) ** 2 / self.num_classes
                cls.bias.fill_(math.log(prior / (1 - prior)))

    def forward_level(self, x: torch.Tensor, level: int) -> torch.Tensor:
        """Tensor[N, C, H, W] -> raw Tensor[N, 1, H, W, 4 * DFL_BINS + classes] for one level."""
        x = self.stems[level](x)
        box = self.box_preds[level](self.box_convs[level](x))  # N,4*bins,H,W
        cls = self.cls_preds[level](self.cls_convs[level](x))  # N,classes,H,W
        return torch.cat((box, cls), dim=1).permute(0, 2, 3, 1)[:, None].contiguous()

    def forward(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        """Per level Tensor[N, C_l, H_l, W_l] -> per level Tensor[N, 1, H_l, W_l, 4 * DFL_BINS + classes]."""
        return [self.forward_level(x, i) for i, x in enumerate(feats)]
