"""CSPDarknet53 backbone of YOLOv5 v6.0 with named stages (paper Sec. III-B)."""

from __future__ import annotations

import torch
from torch import nn

from .blocks import C3, SPPF, Conv, make_divisible


def scaled_depth(n: int, depth_multiple: float) -> int:
    """Number of repeated blocks after YOLOv5's depth scaling."""
    return max(round(n * depth_multiple), 1) if n > 1 else n


class CSPDarknet(nn.Module):
    """Per-frame backbone returning the P2/4, P3/8, P4/16 and P5/32 feature maps.

    Widths are (64, 128, 256, 512, 1024) x width_multiple, rounded up to multiples of 8.
    """

    def __init__(self, depth_multiple: float, width_multiple: float) -> None:
        super().__init__()
        c1, c2, c3, c4, c5 = (make_divisible(c * width_multiple) for c in (64, 128, 256, 512, 1024))
        d3, d6, d9 = (scaled_depth(n, depth_multiple) for n in (3, 6, 9))
        self.channels = (c2, c3, c4, c5)
        self.stem = Conv(3, c1, 6, 2, 2)                                     # 3 -> c1, /2
        self.stage2 = nn.Sequential(Conv(c1, c2, 3, 2), C3(c2, c2, d3))       # /4
        self.stage3 = nn.Sequential(Conv(c2, c3, 3, 2), C3(c3, c3, d6))       # /8
        self.stage4 = nn.Sequential(Conv(c3, c4, 3, 2), C3(c4, c4, d9))       # /16
        self.stage5 = nn.Sequential(Conv(c4, c5, 3, 2), C3(c5, c5, d3), SPPF(c5, c5, 5))  # /32

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """N,3,H,W -> (N,c2,H/4,W/4), (N,c3,H/8,W/8), (N,c4,H/16,W/16), (N,c5,H/32,W/32)."""
        p2 = self.stage2(self.stem(x))
        p3 = self.stage3(p2)
        p4 = self.stage4(p3)
        return p2, p3, p4, self.stage5(p4)
