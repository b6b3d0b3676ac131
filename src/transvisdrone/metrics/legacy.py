"""The AP the published TransVisDrone code printed, to compare with the paper's tables.

The published evaluation (YOLOv5 v6.0's validation loop) differs from `metrics.evaluate` in
three ways, reproduced here on purpose:

1. A frame with targets and no prediction at all adds its targets to the recall denominator
   twice (a defect: such frames lower recall and AP more than they should).
2. Matching: each prediction (in descending score order) picks the target of its class it
   overlaps most, if IoU >= 0.5; a target picked by several keeps the best-scored of them. The
   pair then counts at each stricter threshold of AP50:95 that its IoU reaches (no re-matching).
3. AP: the precision envelope, with precision 1 at recall 0 and 0 at recall 1, is sampled at
   101 evenly spaced recalls by linear interpolation and integrated with the trapezoid rule
   (not the paper's 11-point AP).

Use `metrics.evaluate` for numbers to report; this exists so users can tell how much of a
difference with the paper comes from the evaluation code.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from .frames import FramePredictions, FrameTruth, pair_frames
from .match import COCO_IOU_THRESHOLDS, pairwise_iou

__all__ = ["legacy_published_ap"]


def _published_match(iou: np.ndarray, same_class: np.ndarray) -> np.ndarray:
    """True positives at `COCO_IOU_THRESHOLDS` of one frame, Array[P, 10] bool.

    `iou` is Array[P, G] with predictions in descending score order; `same_class` Array[P, G] bool.
    """
    tp = np.zeros((iou.shape[0], len(COCO_IOU_THRESHOLDS)), dtype=bool)
    candidates = np.where(same_class & (iou >= COCO_IOU_THRESHOLDS[0]), iou, -1.0)
    if iou.size == 0 or candidates.max() < 0:
        return tp
    best_target = candidates.argmax(axis=1)  # each prediction's most overlapping target
    taken = np.zeros(iou.shape[1], dtype=bool)
    for p in np.flatnonzero(candidates.max(axis=1) >= 0):  # ascending index = descending score
        g = best_target[p]
        if not taken[g]:
            taken[g] = True
            tp[p] = iou[p, g] >= COCO_IOU_THRESHOLDS
    return tp


def _published_ap(recall: np.ndarray, precision: np.ndarray) -> float:
    """101-point interpolated AP, trapezoid integration, as YOLOv5 v6.0's `compute_ap`."""
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.concatenate(([1.0], precision, [0.0]))
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    x = np.linspace(0.0, 1.0, 101)
    return float(np.trapezoid(np.interp(x, mrec, mpre), x))


def legacy_published_ap(truths: Sequence[FrameTruth],
                        predictions: Iterable[FramePredictions]) -> dict[str, object]:
    """AP50 and AP50:95 as the published code would have printed them (see the module docstring).

    Args:
        truths: One per scored frame, as for `metrics.evaluate`.
        predictions: At most one per scored frame.

    Returns:
        `{"ap50": float, "ap50_95": float, "targets_counted": int, "per_class": {str(class):
        {"ap50", "ap50_95"}}}`, means over the classes with targets; `targets_counted` includes
        the double-counted targets.
    """
    scores, classes, tps, gt_classes = [], [], [], []
    for truth, pred in pair_frames(truths, predictions):
        order = np.argsort(-pred.scores, kind="stable")
        iou = pairwise_iou(pred.boxes_xyxy[order], truth.boxes_xyxy)
        same_class = pred.classes[order][:, None] == truth.classes[None, :]
        scores.append(pred.scores[order]), classes.append(pred.classes[order])
        tps.append(_published_match(iou, same_class))
        gt_classes.append(truth.classes)
        if len(pred.scores) == 0:
            gt_classes.append(truth.classes)  # the published code's double count
    all_scores, all_classes, tp = np.concatenate(scores), np.concatenate(classes), np.concatenate(tps)
    order = np.argsort(-all_scores, kind="stable")
    all_classes, tp = all_classes[order], tp[order]
    targets = np.concatenate(gt_classes)
    per_class: dict[str, dict[str, float]] = {}
    for c in np.unique(targets):
        sel = all_classes == c
        n_targets = int((targets == c).sum())
        aps = np.zeros(tp.shape[1])
        if sel.any():
            ctp = np.cumsum(tp[sel], axis=0, dtype=np.float64)
            precision = ctp / np.arange(1, len(ctp) + 1)[:, None]
            aps = np.array([_published_ap(ctp[:, k] / n_targets, precision[:, k])
                            for k in range(tp.shape[1])])
        per_class[str(int(c))] = {"ap50": float(aps[0]), "ap50_95": float(aps.mean())}
    mean = {k: float(np.mean([v[k] for v in per_class.values()])) if per_class else None
            for k in ("ap50", "ap50_95")}
    return {**mean, "targets_counted": len(targets), "per_class": per_class}
