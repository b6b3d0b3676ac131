"""Precision-recall curves and the three AP interpolations (VOC 11-point, all-point, COCO 101-point).

Recall points are compared with a 1e-9 tolerance, so a recall of exactly 3/10 reaches the 0.3
point; the VOC and COCO reference code compare floats exactly and can miss such a point by one
ulp. Apart from that the values equal theirs.
"""

from __future__ import annotations

import numpy as np

_RECALL_TOLERANCE = 1e-9


def precision_recall(tp: np.ndarray, num_targets: int) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative precision and recall down a score-sorted list of predictions.

    Args:
        tp: Array[N, K] bool true-positive flags, predictions sorted by descending score, one
            column per IoU threshold.
        num_targets: Number of targets (> 0).

    Returns:
        `(precision, recall)`, each Array[N, K]: after keeping the i + 1 best predictions.
    """
    ctp = np.cumsum(tp, axis=0, dtype=np.float64)
    kept = np.arange(1, len(tp) + 1, dtype=np.float64)[:, None]
    return ctp / kept, ctp / num_targets


def ap_voc11(recall: np.ndarray, precision: np.ndarray) -> float:
    """VOC2007 11-point AP: mean over r in {0, 0.1, ..., 1} of the best precision at recall >= r.

    Args:
        recall: Array[N] non-decreasing recall after each prediction.
        precision: Array[N] precision after each prediction.

    Returns:
        AP in [0, 1]; 0 when there is no prediction.
    """
    points = np.linspace(0.0, 1.0, 11)
    total = 0.0
    for r in points:
        reached = recall >= r - _RECALL_TOLERANCE
        total += float(precision[reached].max()) if reached.any() else 0.0
    return total / len(points)


def ap_all_point(recall: np.ndarray, precision: np.ndarray) -> float:
    """VOC2010+ all-point AP: area under the precision envelope at every recall change.

    Args:
        recall: Array[N] non-decreasing recall after each prediction.
        precision: Array[N] precision after each prediction.

    Returns:
        AP in [0, 1].
    """
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.concatenate(([0.0], precision, [0.0]))
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]  # best precision at this recall or beyond
    steps = np.flatnonzero(mrec[1:] != mrec[:-1])
    return float(np.sum((mrec[steps + 1] - mrec[steps]) * mpre[steps + 1]))


def ap_coco101(recall: np.ndarray, precision: np.ndarray) -> float:
    """COCO 101-point AP: mean over r in {0, 0.01, ..., 1} of the envelope precision at the first
    prediction whose recall is >= r (0 where recall never reaches r), as pycocotools computes it.

    Args:
        recall: Array[N] non-decreasing recall after each prediction.
        precision: Array[N] precision after each prediction.

    Returns:
        AP in [0, 1].
    """
    points = np.linspace(0.0, 1.0, 101)
    if len(recall) == 0:
        return 0.0
    envelope = np.maximum.accumulate(np.asarray(precision, dtype=np.float64)[::-1])[::-1]
    first = np.searchsorted(recall, points - _RECALL_TOLERANCE, side="left")
    sampled = np.where(first < len(recall), envelope[np.minimum(first, len(recall) - 1)], 0.0)
    return float(sampled.mean())
