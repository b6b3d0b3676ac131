"""Parameter and FLOP counts of a model (FLOPs counted by torch.utils.flop_counter)."""

from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode

from . import TransVisDrone


def count_parameters(model: torch.nn.Module) -> int:
    """Number of trainable and frozen parameters (BatchNorm running statistics excluded, as YOLOv5)."""
    return sum(p.numel() for p in model.parameters())


@torch.no_grad()
def gflops_per_frame(model: TransVisDrone, img_size: int = 640) -> dict[str, float]:
    """GFLOPs (2 x multiply-adds) per frame of a T-frame clip at `img_size` x `img_size`, by part.

    Returns:
        `total`, `backbone_neck`, `temporal` and `head` GFLOPs per frame.
    """
    t = model.num_frames
    frames = torch.zeros(t, 3, img_size, img_size, device=next(model.parameters()).device)
    was_training = model.training
    model.eval()
    counts = {}
    with FlopCounterMode(display=False) as counter:
        feats = model.extract(frames)
    counts["backbone_neck"] = counter.get_total_flops()
    with FlopCounterMode(display=False) as counter:
        feats = model.mix(feats)
    counts["temporal"] = counter.get_total_flops()
    with FlopCounterMode(display=False) as counter:
        model.head(feats)
    counts["head"] = counter.get_total_flops()
    model.train(was_training)
    out = {k: v / t / 1e9 for k, v in counts.items()}
    out["total"] = sum(out.values())
    return out
