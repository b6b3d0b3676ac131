"""Detection metrics over the scored frames of a dataset, independent of the model.

The paper's protocol (Evaluation Protocol, §4.2): a prediction is a true positive when it matches
a target of its class at IoU >= 0.5, one-to-one, greedily by descending score; AP is the VOC
11-point interpolation; precision and recall are reported at the confidence of best F1. Besides
the paper's AP (`ap50`) this reports the all-point and COCO 101-point AP at the same IoU, the COCO
AP50:95, the false positives per frame (FPPI), and the recall by target size. A frame with targets
and no prediction counts its targets once (see `metrics_legacy` for what the published code printed).

Usage::

    metrics = evaluate(truths, predictions)        # lists of FrameTruth / FramePredictions
    json.dump(metrics.to_dict(), file)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .ap import ap_all_point, ap_coco101, ap_voc11, precision_recall
from .frames import FramePredictions, FrameTruth, pair_frames
from .match import COCO_IOU_THRESHOLDS, match_frame

__all__ = ["SIZE_BINS", "ClassMetrics", "Curves", "FramePredictions", "FrameTruth", "Metrics", "evaluate"]

#: Target size bins by the box's longer side in pixels: (name, lower bound inclusive, upper exclusive).
SIZE_BINS: tuple[tuple[str, float, float], ...] = (
    ("<16", 0.0, 16.0), ("16-32", 16.0, 32.0), ("32-64", 32.0, 64.0), (">64", 64.0, np.inf))


@dataclass
class ClassMetrics:
    """Metrics of one class. AP and precision / recall / F1 are None when the class has no target.

    The precision / recall / F1 are taken at the dataset-wide best-F1 confidence
    (`Metrics.conf_best_f1`), not at a per-class one, and so is `recall_by_size` (see
    `Metrics`). `pr_precision` / `pr_recall` are Array[N] float, the curve at the matching IoU
    after each of the class's N predictions (empty for a class without targets).
    """

    class_id: int
    targets: int
    predictions: int
    ap50: float | None
    ap50_all_point: float | None
    ap50_coco: float | None
    ap50_95: float | None
    precision: float | None
    recall: float | None
    f1: float | None
    recall_by_size: dict[str, float | None]
    pr_precision: np.ndarray = field(repr=False)
    pr_recall: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (the curve is left out)."""
        return {k: getattr(self, k) for k in ("targets", "predictions", "ap50", "ap50_all_point", "ap50_coco",
                                              "ap50_95", "precision", "recall", "f1", "recall_by_size")}


@dataclass
class Curves:
    """Operating points at every distinct prediction confidence, each Array[K] float.

    `confidence` descends; `precision`, `recall` and `f1` are means over the classes that have
    targets; `fppi` counts false positives of every class per scored frame.
    """

    confidence: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    f1: np.ndarray
    fppi: np.ndarray


@dataclass
class Metrics:
    """Dataset metrics: means over the classes with targets, counts, and the per-class breakdown.

    `conf_best_f1` is None when there is no target or no prediction. Without any prediction,
    precision, recall, F1 and FPPI are 0 (nothing kept); without any target, AP, precision,
    recall, F1 and FPPI are None (undefined). `recall_by_size` maps each `SIZE_BINS` name to the
    recall of the targets of that size at `conf_best_f1` (None for an empty bin); the bin `>64`
    holds sides >= 64 px.
    """

    ap50: float | None
    ap50_all_point: float | None
    ap50_coco: float | None
    ap50_95: float | None
    precision: float | None
    recall: float | None
    f1: float | None
    conf_best_f1: float | None
    fppi: float | None
    frames: int
    targets: int
    predictions: int
    iou_threshold: float
    recall_by_size: dict[str, float | None]
    targets_by_size: dict[str, int]
    per_class: dict[int, ClassMetrics]
    curves: Curves = field(repr=False)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict of every field but the curves; `per_class` is keyed by str(class id)."""
        scalars = ("ap50", "ap50_all_point", "ap50_coco", "ap50_95", "precision", "recall", "f1",
                   "conf_best_f1", "fppi", "frames", "targets", "predictions", "iou_threshold",
                   "recall_by_size", "targets_by_size")
        out: dict[str, object] = {k: getattr(self, k) for k in scalars}
        out["per_class"] = {str(c): m.to_dict() for c, m in sorted(self.per_class.items())}
        return out


@dataclass
class _Pooled:
    """Matches of all scored frames, predictions sorted by descending score.

    `tp` is Array[N, 11]: column 0 at the matching IoU, columns 1..10 at `COCO_IOU_THRESHOLDS`.
    `gt_match_score` is Array[M]: the score of the prediction matched to each target at the
    matching IoU, -inf when none.
    """

    scores: np.ndarray
    classes: np.ndarray
    tp: np.ndarray
    gt_classes: np.ndarray
    gt_sizes: np.ndarray
    gt_match_score: np.ndarray
    frames: int


def _pool_matches(pairs: Sequence[tuple[FrameTruth, FramePredictions]], iou_threshold: float) -> _Pooled:
    """Match every frame and concatenate the results (the targets of each frame exactly once)."""
    thresholds = np.concatenate(([iou_threshold], COCO_IOU_THRESHOLDS))
    scores, classes, tps, gt_classes, gt_sizes, gt_scores = [], [], [], [], [], []
    for truth, pred in pairs:
        tp, gt_match = match_frame(truth.boxes_xyxy, truth.classes, pred.boxes_xyxy, pred.scores,
                                   pred.classes, thresholds)
        matched = gt_match[:, 0]
        gt_score = np.full(len(matched), -np.inf)
        gt_score[matched >= 0] = pred.scores[matched[matched >= 0]]
        wh = truth.boxes_xyxy[:, 2:] - truth.boxes_xyxy[:, :2]
        scores.append(pred.scores), classes.append(pred.classes), tps.append(tp)
        gt_classes.append(truth.classes), gt_sizes.append(wh.max(axis=1)), gt_scores.append(gt_score)
    all_scores = np.concatenate(scores)
    order = np.argsort(-all_scores, kind="stable")
    return _Pooled(all_scores[order], np.concatenate(classes)[order], np.concatenate(tps)[order],
                   np.concatenate(gt_classes), np.concatenate(gt_sizes), np.concatenate(gt_scores),
                   len(pairs))


def _class_ap(tp: np.ndarray, num_targets: int) -> tuple[float, float, float, float]:
    """(11-point, all-point, COCO 101-point) AP at the matching IoU and COCO AP50:95 of one class."""
    if len(tp) == 0:
        return 0.0, 0.0, 0.0, 0.0
    precision, recall = precision_recall(tp, num_targets)
    ap50_95 = np.mean([ap_coco101(recall[:, k], precision[:, k]) for k in range(1, tp.shape[1])])
    return (ap_voc11(recall[:, 0], precision[:, 0]), ap_all_point(recall[:, 0], precision[:, 0]),
            ap_coco101(recall[:, 0], precision[:, 0]), float(ap50_95))


def _operating_points(tp: np.ndarray, scores: np.ndarray, num_targets: int,
                      confidence: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Precision, recall and F1 (each Array[K]) keeping the predictions with score >= each confidence.

    Precision is 0 where no prediction is kept. `tp` Array[N] bool and `scores` Array[N] are
    sorted by descending score.
    """
    kept = np.searchsorted(-scores, -confidence, side="right")  # how many scores >= each confidence
    ctp = np.concatenate(([0.0], np.cumsum(tp, dtype=np.float64)))[kept]
    precision = np.divide(ctp, kept, out=np.zeros_like(ctp), where=kept > 0)
    recall = ctp / num_targets
    f1 = np.divide(2 * precision * recall, precision + recall, out=np.zeros_like(ctp),
                   where=precision + recall > 0)
    return precision, recall, f1


def _size_recall(pooled: _Pooled, conf: float | None,
                 targets: np.ndarray | slice = slice(None)) -> tuple[dict[str, float | None], dict[str, int]]:
    """Recall per `SIZE_BINS` bin at confidence `conf` (nothing recalled when None), and bin counts,
    over the `targets` selected (all by default)."""
    recalled = pooled.gt_match_score[targets] >= (np.inf if conf is None else conf)
    sizes = pooled.gt_sizes[targets]
    recall: dict[str, float | None] = {}
    counts: dict[str, int] = {}
    for name, low, high in SIZE_BINS:
        in_bin = (sizes >= low) & (sizes < high)
        counts[name] = int(in_bin.sum())
        recall[name] = float(recalled[in_bin].mean()) if in_bin.any() else None
    return recall, counts


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _sweep(pooled: _Pooled, with_targets: list[int]) -> tuple[Curves, dict[int, tuple[np.ndarray, ...]]]:
    """Operating points at every distinct confidence: the mean curves and per class (P, R, F1)."""
    confidence = np.unique(pooled.scores)[::-1]
    points = {}
    for c in with_targets:
        sel = pooled.classes == c
        num_targets = int((pooled.gt_classes == c).sum())
        points[c] = _operating_points(pooled.tp[sel, 0], pooled.scores[sel], num_targets, confidence)
    means = [np.mean([points[c][i] for c in with_targets], axis=0) if with_targets
             else np.zeros(len(confidence)) for i in range(3)]
    kept = np.searchsorted(-pooled.scores, -confidence, side="right")
    fppi = np.concatenate(([0.0], np.cumsum(~pooled.tp[:, 0], dtype=np.float64)))[kept] / pooled.frames
    return Curves(confidence, *means, fppi=fppi), points


def _class_metrics(pooled: _Pooled, class_id: int, points: tuple[np.ndarray, ...] | None,
                   best: int | None, conf: float | None) -> ClassMetrics:
    """One class's AP, and its P / R / F1 and size recall at the operating point `best` (index
    into the sweep, at confidence `conf`)."""
    sel = pooled.classes == class_id
    is_class = pooled.gt_classes == class_id
    n_targets = int(is_class.sum())
    if n_targets == 0:
        no_curve = np.zeros(0)
        return ClassMetrics(class_id, 0, int(sel.sum()), None, None, None, None, None, None, None,
                            dict.fromkeys(name for name, _, _ in SIZE_BINS), no_curve, no_curve)
    aps = _class_ap(pooled.tp[sel], n_targets)
    prf = (0.0, 0.0, 0.0) if best is None or points is None else tuple(float(p[best]) for p in points)
    pr_precision, pr_recall = precision_recall(pooled.tp[sel, :1], n_targets)
    size_recall = _size_recall(pooled, conf, is_class)[0]
    return ClassMetrics(class_id, n_targets, int(sel.sum()), *aps, *prf, size_recall,
                        pr_precision=pr_precision[:, 0], pr_recall=pr_recall[:, 0])


def evaluate(truths: Sequence[FrameTruth], predictions: Iterable[FramePredictions],
             iou_threshold: float = 0.5) -> Metrics:
    """Score predictions against the ground truth of the scored frames.

    Args:
        truths: One per scored frame, with empty arrays for a frame without targets.
        predictions: At most one per scored frame; a frame without any counts as no detection.
        iou_threshold: IoU of a true positive for `ap50*`, precision, recall, F1, FPPI and the
            size bins (the keys keep their names at another value; `iou_threshold` records it).

    Returns:
        The `Metrics`. The best-F1 confidence maximises the mean F1 over the classes with
        targets (the highest such confidence on a tie).

    Raises:
        DataError: Malformed frames, duplicates, or predictions on a frame absent from `truths`.
    """
    pooled = _pool_matches(pair_frames(truths, predictions), iou_threshold)
    class_ids = sorted(set(pooled.gt_classes.tolist()) | set(pooled.classes.tolist()))
    with_targets = [c for c in class_ids if (pooled.gt_classes == c).any()]
    curves, points = _sweep(pooled, with_targets)
    best = int(np.argmax(curves.f1)) if with_targets and len(curves.confidence) else None
    conf = None if best is None else float(curves.confidence[best])
    per_class = {c: _class_metrics(pooled, c, points.get(c), best, conf) for c in class_ids}
    recall_by_size, targets_by_size = _size_recall(pooled, conf)
    # without any prediction the operating point is "keep nothing": P, R, F1, FPPI all 0
    fallback = 0.0 if with_targets else None

    def at_best(curve: np.ndarray) -> float | None:
        return float(curve[best]) if best is not None else fallback

    scored = [per_class[c] for c in with_targets]
    return Metrics(
        ap50=_mean([m.ap50 for m in scored]), ap50_all_point=_mean([m.ap50_all_point for m in scored]),
        ap50_coco=_mean([m.ap50_coco for m in scored]), ap50_95=_mean([m.ap50_95 for m in scored]),
        precision=at_best(curves.precision), recall=at_best(curves.recall), f1=at_best(curves.f1),
        conf_best_f1=conf, fppi=at_best(curves.fppi), frames=pooled.frames, targets=len(pooled.gt_classes),
        predictions=len(pooled.scores), iou_threshold=float(iou_threshold), recall_by_size=recall_by_size,
        targets_by_size=targets_by_size, per_class=per_class, curves=curves)
