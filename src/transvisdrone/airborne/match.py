"""AOT detection-to-object matching: extended IoU, match / no-match, false positives, and the
score and track-length filters, as the challenge's airborne metrics compute them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..metrics.match import pairwise_iou
from .io import AotDetections, AotGroundTruth

#: Boxes under this area (px²) are extended to it before IoU, when the object's box is that small.
MIN_OBJECT_AREA = 100.0
#: IoU of a match.
MATCH_IOU = 0.2
#: IoU under which a detection does not match an object ("no match"); in between is neither.
NO_MATCH_IOU = 0.02


def _ltwh_to_xyxy(box_ltwh: np.ndarray) -> np.ndarray:
    return np.concatenate((box_ltwh[:, :2], box_ltwh[:, :2] + box_ltwh[:, 2:]), axis=1)


def extend_to_area(box_ltwh: np.ndarray, min_area: float = MIN_OBJECT_AREA) -> np.ndarray:
    """Scale boxes under `min_area` about their centre to exactly `min_area`, keeping aspect ratio.

    Args:
        box_ltwh: Array[N, 4] `[left, top, w, h]`, pixels.
        min_area: Area in px².

    Returns:
        Array[N, 4]; boxes with zero width or height (no aspect ratio) are left as they are.
    """
    out = np.array(box_ltwh, dtype=np.float64).reshape(-1, 4)
    area = out[:, 2] * out[:, 3]
    small = (area < min_area) & (area > 0)
    scale = np.sqrt(min_area / area[small])[:, None]
    centre = out[small, :2] + out[small, 2:] / 2
    size = out[small, 2:] * scale
    out[small] = np.concatenate((centre - size / 2, size), axis=1)
    return out


def extended_iou(object_ltwh: np.ndarray, detection_ltwh: np.ndarray,
                 min_area: float = MIN_OBJECT_AREA) -> np.ndarray:
    """The challenge's IoU: an object box under `min_area` is extended to it (`extend_to_area`),
    and so is a detection under `min_area` compared with such an object; nothing is extended for
    larger objects.

    Args:
        object_ltwh: Array[G, 4] ground-truth `[left, top, w, h]`, pixels.
        detection_ltwh: Array[D, 4] detections, same format.
        min_area: Area in px².

    Returns:
        Array[D, G] IoU.
    """
    small_object = object_ltwh[:, 2] * object_ltwh[:, 3] < min_area
    objects = _ltwh_to_xyxy(extend_to_area(object_ltwh, min_area))
    plain = pairwise_iou(_ltwh_to_xyxy(detection_ltwh), objects)
    extended = pairwise_iou(_ltwh_to_xyxy(extend_to_area(detection_ltwh, min_area)), objects)
    return np.where(small_object[None, :], extended, plain)


@dataclass
class AotMatches:
    """Matches of all detections, before any filtering (each detection is judged on its own).

    Attributes:
        false_positive: Array[D] bool, IoU < `NO_MATCH_IOU` with every object in its image.
        pair_row: Array[M] int ground-truth row of each (row, detection) pair with IoU >= `MATCH_IOU`.
        pair_detection: Array[M] int detection of each such pair.
    """

    false_positive: np.ndarray
    pair_row: np.ndarray
    pair_detection: np.ndarray


def match_detections(gt: AotGroundTruth, dets: AotDetections) -> AotMatches:
    """Compare every detection with every object (planned or not) in its image; not one-to-one."""
    row_order = np.argsort(gt.row_image, kind="stable")
    row_bounds = np.searchsorted(gt.row_image[row_order], np.arange(len(gt.image_names) + 1))
    det_order = np.argsort(dets.image, kind="stable")
    det_images, det_starts = np.unique(dets.image[det_order], return_index=True)
    det_bounds = np.append(det_starts, len(det_order))
    false_positive = np.ones(len(dets.image), dtype=bool)  # no object in the image: all false
    pair_row, pair_det = [], []
    for k, image in enumerate(det_images):
        rows = row_order[row_bounds[image]:row_bounds[image + 1]]
        if len(rows) == 0:
            continue
        det = det_order[det_bounds[k]:det_bounds[k + 1]]
        iou = extended_iou(gt.row_box_ltwh[rows], dets.box_ltwh[det])  # D_i, G_i
        false_positive[det] = (iou < NO_MATCH_IOU).all(axis=1)
        d, g = np.nonzero(iou >= MATCH_IOU)
        pair_row.append(rows[g])
        pair_det.append(det[d])
    empty = np.zeros(0, dtype=np.int64)
    return AotMatches(false_positive, np.concatenate(pair_row) if pair_row else empty,
                      np.concatenate(pair_det) if pair_det else empty)


def keep_detections(gt: AotGroundTruth, dets: AotDetections, min_score: float,
                    min_track_len: int) -> np.ndarray:
    """Array[D] bool: score >= `min_score` first; then, when `min_track_len` L > 0, only the
    detections whose frame minus their track's first (kept) frame, plus 1, is >= L."""
    keep = dets.score >= min_score
    if min_track_len <= 0 or not keep.any():
        return keep
    frames = gt.image_frame[dets.image]
    first = np.full(len(dets.tracks), np.iinfo(np.int64).max)
    np.minimum.at(first, dets.track[keep], frames[keep])
    return keep & (frames - first[dets.track] + 1 >= min_track_len)
