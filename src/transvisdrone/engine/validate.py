"""Validation during training: the evaluation loop of `transvisdrone val` on the val split's videos."""

from __future__ import annotations

import torch

from ..api import Detector
from ..data.video import Video
from ..metrics.evaluate import Metrics, evaluate
from ..models import TransVisDrone
from .evaluation import eval_settings, evaluate_videos


@torch.inference_mode()
def validate(model: TransVisDrone, videos: list[Video], device: torch.device, img_size: int | None, every: int,
             conf: float = 0.001, iou: float = 0.6) -> Metrics:
    """AP50 and best-F1 P/R of `model` on every `every`-th labelled frame of `videos` (the paper's
    protocol), each frame's backbone + neck computed once, at `img_size` or, when it is None, at each
    video's own resolution. Leaves `model` in eval mode."""
    settings = eval_settings(img_size=img_size, conf=conf, iou=iou)
    result = evaluate_videos(Detector(model, device), videos, every, settings, progress=False)
    return evaluate(result.truths, result.predictions)
