"""PAN neck of YOLOv5 v6.0 (top-down then bottom-up), with the optional P2/4 level."""

from __future__ import annotations

import torch
from torch import nn

from .backbone import scaled_depth
from .blocks import C3, Conv


def _up_cat(x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
    """Nearest 2x upsample of `x`, concatenated with `skip` along channels."""
    return torch.cat((nn.functional.interpolate(x, scale_factor=2.0, mode="nearest"), skip), dim=1)


class PAN(nn.Module):
    """Fuses backbone maps into the detection levels (P3, P4, P5), or (P2, P3, P4, P5) with `p2`.

    Output widths: P2 c2, P3 c3, P4 c4, P5 c5 (the backbone's widths).
    """

    def __init__(self, channels: tuple[int, int, int, int], depth_multiple: float, p2: bool = False) -> None:
        super().__init__()
        c2, c3, c4, c5 = channels
        n = scaled_depth(3, depth_multiple)
        self.p2 = p2
        self.lateral5 = Conv(c5, c4, 1)
        self.top_down4 = C3(2 * c4, c4, n, shortcut=False)
        self.lateral4 = Conv(c4, c3, 1)
        self.top_down3 = C3(2 * c3, c3, n, shortcut=False)
        if p2:
            self.lateral3 = Conv(c3, c2, 1)
            self.top_down2 = C3(2 * c2, c2, 1, shortcut=False)
            self.down2 = Conv(c2, c2, 3, 2)
            self.bottom_up3 = C3(2 * c2, c3, n, shortcut=False)
        self.down3 = Conv(c3, c3, 3, 2)
        self.bottom_up4 = C3(2 * c3, c4, n, shortcut=False)
        self.down4 = Conv(c4, c4, 3, 2)
        self.bottom_up5 = C3(2 * c4, c5, n, shortcut=False)
        self.out_channels = ((c2,) if p2 else ()) + (c3, c4, c5)

    def forward(self, feats: tuple[torch.Tensor, ...]) -> list[torch.Tensor]:
        """(P2, P3, P4, P5) backbone maps -> detection-level maps, finest first."""
        b2, b3, b4, b5 = feats
        l5 = self.lateral5(b5)                            # N,c4,H/32
        l4 = self.lateral4(self.top_down4(_up_cat(l5, b4)))  # N,c3,H/16
        p3 = self.top_down3(_up_cat(l4, b3))              # N,c3,H/8
        outs = []
        if self.p2:
            l3 = self.lateral3(p3)                        # N,c2,H/8
            p2 = self.top_down2(_up_cat(l3, b2))          # N,c2,H/4
            p3 = self.bottom_up3(torch.cat((self.down2(p2), l3), 1))  # N,c3,H/8
            outs.append(p2)
        p4 = self.bottom_up4(torch.cat((self.down3(p3), l4), 1))  # N,c4,H/16
        p5 = self.bottom_up5(torch.cat((self.down4(p4), l5), 1))  # N,c5,H/32
        return outs + [p3, p4, p5]
