"""YOLOv5 detect head: one 1x1 conv per level predicting (x, y, w, h, obj, classes) per anchor."""

from __future__ import annotations

import math

import torch
from torch import nn


class DetectHead(nn.Module):
    """Raw YOLO predictions per level.

    Args:
        in_channels: Channels of each level, finest first.
        num_classes: Number of classes.
        anchors: Per level, flat (w, h) pairs in input pixels.
        strides: Stride of each level in input pixels.
    """

    def __init__(self, in_channels: tuple[int, ...], num_classes: int, anchors: list[list[float]],
                 strides: tuple[int, ...]) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.num_outputs = num_classes + 5
        self.num_anchors = len(anchors[0]) // 2
        self.strides = strides
        # anchors in input pixels, Tensor[levels, anchors, 2]; not saved: the config holds them
        self.register_buffer("anchors", torch.tensor(anchors).float().view(len(anchors), -1, 2), persistent=False)
        self.m = nn.ModuleList(nn.Conv2d(c, self.num_outputs * self.num_anchors, 1) for c in in_channels)
        self.initialize_biases()

    def initialize_biases(self) -> None:
        """YOLOv5's prior: about 8 objects per 640 px image, class probability 0.6 / (nc - 0.99)."""
        for conv, stride in zip(self.m, self.strides, strict=True):
            bias = conv.bias.view(self.num_anchors, -1)
            with torch.no_grad():
                bias[:, 4] += math.log(8 / (640 / stride) ** 2)
                bias[:, 5:] += math.log(0.6 / (self.num_classes - 0.99))

    def forward_level(self, x: torch.Tensor, level: int) -> torch.Tensor:
        """Tensor[N, C, H, W] -> raw Tensor[N, anchors, H, W, 5 + classes] for one level."""
        n, _, h, w = x.shape
        return self.m[level](x).view(n, self.num_anchors, self.num_outputs, h, w).permute(0, 1, 3, 4, 2).contiguous()

    def forward(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        """Per level Tensor[N, C_l, H_l, W_l] -> per level Tensor[N, anchors, H_l, W_l, 5 + classes]."""
        return [self.forward_level(x, i) for i, x in enumerate(feats)]
