"""Box overlap and greedy one-to-one matching of one frame's predictions to its targets.

Pure numpy, independent of the model: the building blocks of `transvisdrone.metrics.evaluate`.
"""

from __future__ import annotations

import numpy as np

#: IoU thresholds of the COCO AP50:95 average, 0.50, 0.55, ..., 0.95.
COCO_IOU_THRESHOLDS: np.ndarray = np.linspace(0.5, 0.95, 10)


#: Most detections and most targets one frame of a user's file may hold: matching costs their
#: product in time and memory (1,000 x 1,000 pairs take some 50 MB; the detector keeps 300).
MAX_BOXES_PER_FRAME = 1000


def pairwise_iou(boxes1_xyxy: np.ndarray, boxes2_xyxy: np.ndarray) -> np.ndarray:
    """Intersection over union of every pair of boxes (areas are `w * h`, no +1 pixel).

    Args:
        boxes1_xyxy: Array[N, 4] corners, pixels.
        boxes2_xyxy: Array[M, 4] corners, same units.

    Returns:
        Array[N, M] float64 in [0, 1]; pairs whose union is empty get 0.
    """
    a = np.asarray(boxes1_xyxy, dtype=np.float64).reshape(-1, 4)[:, None, :]
    b = np.asarray(boxes2_xyxy, dtype=np.float64).reshape(-1, 4)[None, :, :]
    inter_w = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    inter_h = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = inter_w * inter_h
    area_a = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
    area_b = (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
    union = area_a + area_b - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def greedy_match(iou: np.ndarray, scores: np.ndarray, threshold: float) -> np.ndarray:
    """Greedy one-to-one matching by descending score (the COCO / VOC rule).

    Each prediction, best score first, takes the still-unmatched target it overlaps most,
    provided that overlap is >= `threshold`; otherwise it is a false positive. Equal scores keep
    their input order.

    Args:
        iou: Array[P, G] overlaps; pairs that may not match (other class) must hold -1.
        scores: Array[P] confidences.
        threshold: Minimum IoU of a match.

    Returns:
        Array[G] int: index of the prediction matched to each target, -1 where none.
    """
    gt_match = np.full(iou.shape[1], -1, dtype=np.int64)
    if iou.size == 0:
        return gt_match
    order = np.argsort(-np.asarray(scores), kind="stable")
    # only predictions overlapping some target enough can match; the rest are false positives
    order = order[iou[order].max(axis=1) >= threshold]
    free = np.ones(iou.shape[1], dtype=bool)
    for p in order:
        overlaps = np.where(free, iou[p], -1.0)
        g = int(np.argmax(overlaps))
        if overlaps[g] >= threshold:
            gt_match[g] = p
            free[g] = False
    return gt_match


def match_frame(gt_boxes_xyxy: np.ndarray, gt_classes: np.ndarray, pred_boxes_xyxy: np.ndarray,
                pred_scores: np.ndarray, pred_classes: np.ndarray,
                thresholds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Match one frame's predictions to its targets, per class, at several IoU thresholds.

    Args:
        gt_boxes_xyxy: Array[G, 4] target corners, pixels.
        gt_classes: Array[G] int.
        pred_boxes_xyxy: Array[P, 4] prediction corners, pixels.
        pred_scores: Array[P] confidences.
        pred_classes: Array[P] int.
        thresholds: Array[K] IoU thresholds, each matched independently.

    Returns:
        `(tp, gt_match)`: Array[P, K] bool, True where the prediction is a true positive at that
        threshold; Array[G, K] int, the matched prediction's index or -1.
    """
    iou = pairwise_iou(pred_boxes_xyxy, gt_boxes_xyxy)
    iou[pred_classes[:, None] != gt_classes[None, :]] = -1.0
    tp = np.zeros((len(pred_scores), len(thresholds)), dtype=bool)
    gt_match = np.full((len(gt_classes), len(thresholds)), -1, dtype=np.int64)
    for k, threshold in enumerate(thresholds):
        gt_match[:, k] = greedy_match(iou, pred_scores, float(threshold))
        matched = gt_match[:, k]
        tp[matched[matched >= 0], k] = True
    return tp, gt_match
