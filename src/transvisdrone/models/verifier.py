"""The verifier network: a small clip classifier that scores how drone-like a detection is.

`inference.verify` cuts the crops it sees and fuses its probability into the detector's score;
`weights.verifier_file` reads and writes its safetensors files.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from ..config import is_int, is_number
from ..errors import ConfigError


@dataclass(frozen=True)
class VerifierConfig:
    """Shape of the verifier.

    Attributes:
        num_frames: T, frames per crop clip (the last one is the scored frame).
        size: Side of a crop after resizing, in pixels.
        context: Crop side as a multiple of the box's longer side.
        min_side: Smallest crop side, in source pixels.
        width: Channels of the first convolution (doubled twice).
        power: Exponent of the verifier's probability in the fused score, >= 0.
    """

    num_frames: int = 5
    size: int = 40
    context: float = 2.0
    min_side: float = 24.0
    width: int = 32
    power: float = 1.0

    def __post_init__(self) -> None:
        limits = {"num_frames": (int, 1, 64), "size": (int, 8, 512), "context": (float, 0.1, 16.0),
                  "min_side": (float, 0.0, 4096.0), "width": (int, 1, 1024), "power": (float, 0.0, 16.0)}
        for name, (kind, low, high) in limits.items():
            value = getattr(self, name)
            if not (is_int(value, low, high) if kind is int else is_number(value) and low <= value <= high):
                raise ConfigError(f"verifier {name} must be {'an integer' if kind is int else 'a number'} in "
                                  f"{low}..{high}, got {value!r:.80}")

    def to_dict(self) -> dict[str, object]:
        return asdict(self)



def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), nn.BatchNorm2d(c_out), nn.SiLU())



class ClipVerifier(nn.Module):
    """Drone-or-not logit of crop clips: the T crops stacked as channels, five 3x3 convolutions
    (two of stride 2), global average pooling, the box's log size, and two linear layers."""

    def __init__(self, cfg: VerifierConfig = VerifierConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.features = nn.Sequential(_conv(3 * cfg.num_frames, w), _conv(w, 2 * w, 2), _conv(2 * w, 2 * w),
                                      _conv(2 * w, 4 * w, 2), _conv(4 * w, 4 * w), nn.AdaptiveAvgPool2d(1),
                                      nn.Flatten())
        self.classify = nn.Sequential(nn.Linear(4 * w + 1, 2 * w), nn.SiLU(), nn.Linear(2 * w, 1))

    def forward(self, crops: torch.Tensor, log_sides: torch.Tensor) -> torch.Tensor:
        """Logits Tensor[N] of crops Tensor[N, T, 3, S, S] in [0, 1] and log_sides Tensor[N]."""
        feats = self.features(crops.flatten(1, 2))
        return self.classify(torch.cat([feats, log_sides[:, None]], dim=1)).squeeze(1)
