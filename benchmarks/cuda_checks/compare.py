"""How far one run's outputs are from a reference run's: raw head outputs and detections.

Detections are matched, not compared in order: NMS keeps ties in any order, and a detection whose
score lies within the tolerance of the threshold may be kept in one run and dropped in the other,
so only the detections that clear the threshold by more than the tolerance must appear in both.
"""

from __future__ import annotations

import numpy as np
import torch

from transvisdrone.inference.postprocess import Detections

#: Largest distance (box coordinates / input side, or score) at which two detections are the same one.
NEAR = 0.1


def raw_error(reference: list[torch.Tensor], other: list[torch.Tensor]) -> dict[str, float]:
    """Largest difference of raw head outputs, per level Tensor[B, T, A, H, W, 5 + C] (any device and dtype).

    Returns:
        `raw_max_abs` and `raw_error`, the max abs difference over the largest reference magnitude
        (at least 1): logits of a few units make it an absolute error, larger ones a relative one.
    """
    worst, scale = 0.0, 1.0
    for ref, got in zip(reference, other, strict=True):
        ref, got = ref.detach().float().cpu(), got.detach().float().cpu()
        worst = max(worst, float((ref - got).abs().max()))
        scale = max(scale, float(ref.abs().max()))
    return {"raw_max_abs": worst, "raw_error": worst / scale}


def _match_frame(ref: Detections, got: Detections, conf: float, margin: float,
                 img_size: int) -> tuple[list[tuple[int, int]], int, int]:
    """Greedy one-to-one matches (reference index, other index) of one frame, best reference score first,
    each to the nearest unused detection of its class, nearest by max(box coordinate difference /
    `img_size`, score difference), if that is at most `NEAR` (farther is another detection).

    Returns:
        The matches and the counts of clear (score >= conf + margin) detections left unmatched in
        the reference (missing) and in the other run (extra).
    """
    used = np.zeros(len(got), bool)
    pairs = []
    for i in np.argsort(-ref.scores, kind="stable"):
        free = np.flatnonzero(~used & (got.classes == ref.classes[i]))
        if not len(free):
            continue
        dist = np.maximum(np.abs(got.boxes_xyxy[free] - ref.boxes_xyxy[i]).max(axis=1) / img_size,
                          np.abs(got.scores[free] - ref.scores[i]))
        j = free[dist.argmin()]
        if dist.min() <= NEAR:
            used[j] = True
            pairs.append((int(i), int(j)))
    matched_ref = {i for i, _ in pairs}
    missing = sum(1 for i in range(len(ref)) if i not in matched_ref and ref.scores[i] >= conf + margin)
    extra = int(((~used) & (got.scores >= conf + margin)).sum())
    return pairs, missing, extra


def compare_detections(reference: list[Detections], other: list[Detections], conf: float, tol: float,
                       img_size: int) -> dict[str, float | int]:
    """Agreement of two runs' detections over the same frames.

    Args:
        reference, other: One `Detections` per frame, boxes in pixels.
        conf: The score threshold both runs used.
        tol: Score tolerance (scores are in [0, 1]); boxes are held to `tol * img_size` pixels.
        img_size: Network input side, px.

    Returns:
        Counts (`reference_detections`, `matched`, `missing`, `extra`) and the largest differences of
        matched pairs (`score_max_abs`, `box_max_px`).
    """
    counts = {"reference_detections": 0, "matched": 0, "missing": 0, "extra": 0}
    score_err, box_err = 0.0, 0.0
    for ref, got in zip(reference, other, strict=True):
        pairs, missing, extra = _match_frame(ref, got, conf, tol, img_size)
        counts["reference_detections"] += len(ref)
        counts["matched"] += len(pairs)
        counts["missing"] += missing
        counts["extra"] += extra
        for i, j in pairs:
            score_err = max(score_err, float(abs(ref.scores[i] - got.scores[j])))
            box_err = max(box_err, float(np.abs(ref.boxes_xyxy[i] - got.boxes_xyxy[j]).max()))
    return {**counts, "score_max_abs": score_err, "box_max_px": box_err}


def detections_agree(numbers: dict[str, float | int], tol: float, img_size: int) -> bool:
    """Whether `compare_detections` numbers are within `tol`: nothing clear missing or extra, and
    every matched pair within `tol` in score and `tol * img_size` px in box."""
    return (numbers["missing"] == 0 and numbers["extra"] == 0 and numbers["matched"] > 0
            and numbers["score_max_abs"] <= tol and numbers["box_max_px"] <= tol * img_size)
