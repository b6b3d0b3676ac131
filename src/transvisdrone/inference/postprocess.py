"""From raw head outputs to detections in original frame pixels (kept outside the model, as in DETR)."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
import torch

from ..data.letterbox import Letterbox
from ..ops import non_max_suppression
from .raw_decoding import RawDecoder


@dataclass
class Detections:
    """Detections of one frame.

    Attributes:
        boxes_xyxy: Array[D, 4] float, original-frame pixels.
        scores: Array[D] float in [0, 1] (objectness x class probability; the anchor-free head's
            class probability).
        classes: Array[D] int class indices.
    """

    boxes_xyxy: np.ndarray
    scores: np.ndarray
    classes: np.ndarray

    def __len__(self) -> int:
        return len(self.scores)


def decode_predictions(raw_levels: list[torch.Tensor], decoder: RawDecoder) -> torch.Tensor:
    """Pre-NMS predictions in YOLOv5's inference layout, for every frame.

    Args:
        raw_levels: Per level Tensor[B, T, A, H_l, W_l, K] (the model's output) or Tensor[N, A, H_l, W_l, K].
        decoder: The head's (`inference.raw_decoding.raw_decoder`).

    Returns:
        Tensor[N, P, 5 + C] with N = B*T: `[cx, cy, w, h]` input pixels, objectness, class probabilities.
    """
    return decoder([r.flatten(0, 1) if r.dim() == 6 else r for r in raw_levels])


def postprocess(raw_levels: list[torch.Tensor], decoder: RawDecoder, letterboxes: list[Letterbox] | None = None,
                conf_threshold: float = 0.25, iou_threshold: float = 0.45, max_detections: int = 300,
                classes: Collection[int] | None = None) -> list[Detections]:
    """Decode, confidence filter, class-aware NMS, and map boxes back through the letterbox.

    Args:
        raw_levels: Per level raw head outputs, Tensor[N, A, H_l, W_l, K] (or [B, T, ...]).
        decoder: The head's (`inference.raw_decoding.raw_decoder`).
        letterboxes: One per image (N of them) to map boxes to original pixels; None keeps input pixels.
        conf_threshold: Minimum score.
        iou_threshold: NMS IoU threshold.
        max_detections: Kept per image.
        classes: Keep only detections of these class indices (None: all). NMS is per class, so this
            equals filtering the output (YOLOv5's `--classes`).

    Returns:
        One `Detections` per image, in order.
    """
    kept = non_max_suppression(decode_predictions(raw_levels, decoder), conf_threshold, iou_threshold,
                               max_detections)
    results = []
    for i, det in enumerate(kept):
        det = det.float().cpu().numpy()
        if classes is not None:
            det = det[np.isin(det[:, 5].astype(np.int64), list(classes))]
        boxes = det[:, :4] if letterboxes is None else letterboxes[i].to_original(det[:, :4])
        results.append(Detections(boxes.astype(np.float32), det[:, 4], det[:, 5].astype(np.int64)))
    return results
