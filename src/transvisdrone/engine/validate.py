"""Validation during training: AP50 and best-F1 P/R of the frame of interest of each eval clip."""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..metrics import FramePredictions, FrameTruth, Metrics, evaluate
from ..models import TransVisDrone
from ..postprocess import postprocess


def _truth(batch: dict, b: int, num_frames: int) -> FrameTruth:
    """Ground truth of clip b's last frame, mapped back to original pixels through its letterbox."""
    rows = batch["targets"][batch["targets"][:, 0] == b * num_frames + num_frames - 1].numpy()
    size = np.array(batch["clips"].shape[-1:-3:-1] * 2, dtype=np.float64)  # W,H,W,H
    cx, cy, w, h = (rows[:, 2:6] * size).T
    boxes = batch["letterboxes"][b].to_original(np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1))
    return FrameTruth(batch["videos"][b], int(batch["frames"][b, -1]), boxes, rows[:, 1].astype(np.int64))


@torch.inference_mode()
def validate(model: TransVisDrone, loader: DataLoader, device: torch.device, conf: float = 0.001,
             iou: float = 0.6) -> Metrics:
    """Run `model` on every eval clip and score the last frame of each (the paper's protocol)."""
    was_training = model.training
    model.eval()
    truths, predictions = [], []
    t = model.num_frames
    for batch in loader:
        raw = [level[:, -1] for level in model(batch["clips"].to(device))]  # last frame only
        dets = postprocess(raw, model.head.anchors, model.strides, batch["letterboxes"], conf, iou)
        for b, det in enumerate(dets):
            truth = _truth(batch, b, t)
            truths.append(truth)
            predictions.append(FramePredictions(truth.video, truth.frame, det.boxes_xyxy, det.scores, det.classes))
    model.train(was_training)
    return evaluate(truths, predictions)
