"""Per-frame ground truth and predictions as the metrics see them, keyed by (video, frame)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import DataError


def _array(value: object, dtype: type, shape_tail: tuple[int, ...], length: int | None,
           what: str, where: str) -> np.ndarray:
    """`value` as an array of `dtype` with shape (N, *shape_tail), N == length when given."""
    try:
        array = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as err:
        raise DataError(f"{where}: {what} is not numeric ({err})") from err
    if array.size == 0:
        array = array.reshape((0, *shape_tail))
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail:
        expected = ", ".join(["N", *map(str, shape_tail)])
        raise DataError(f"{where}: {what} has shape {array.shape}, expected ({expected})")
    if length is not None and len(array) != length:
        raise DataError(f"{where}: {what} has {len(array)} entries but there are {length} boxes")
    if np.issubdtype(array.dtype, np.floating) and not np.isfinite(array).all():
        raise DataError(f"{where}: {what} holds NaN or infinite values")
    return array


@dataclass
class FrameTruth:
    """The targets of one scored frame.

    Every frame that is scored must have one, with empty arrays when it has no target: the set of
    `FrameTruth` is the set of scored frames (it fixes the FPPI denominator).

    Attributes:
        video: Video (clip) name.
        frame: Frame number in the video.
        boxes_xyxy: Array[G, 4] float, corners in original-frame pixels.
        classes: Array[G] int class indices.
        target_ids: Optional Array[G] int identity of each target within its video (needed by
            `encounter_rate` when a frame holds more than one target).
    """

    video: str
    frame: int
    boxes_xyxy: np.ndarray
    classes: np.ndarray
    target_ids: np.ndarray | None = None

    def __post_init__(self) -> None:
        where = f"video {self.video!r} frame {self.frame}"
        self.frame = int(self.frame)
        self.boxes_xyxy = _array(self.boxes_xyxy, np.float64, (4,), None, "ground-truth boxes_xyxy", where)
        n = len(self.boxes_xyxy)
        self.classes = _array(self.classes, np.int64, (), n, "ground-truth classes", where)
        if self.target_ids is not None:
            self.target_ids = _array(self.target_ids, np.int64, (), n, "ground-truth target_ids", where)
        if (self.boxes_xyxy[:, 2:] < self.boxes_xyxy[:, :2]).any():
            raise DataError(f"{where}: a ground-truth box has x2 < x1 or y2 < y1 (expected x1, y1, x2, y2)")

    @property
    def key(self) -> tuple[str, int]:
        """(video, frame)."""
        return self.video, self.frame


@dataclass
class FramePredictions:
    """The detections of one scored frame (after NMS), in original-frame pixels.

    Attributes:
        video: Video (clip) name.
        frame: Frame number in the video.
        boxes_xyxy: Array[P, 4] float corners, pixels.
        scores: Array[P] float confidences in [0, 1].
        classes: Array[P] int class indices.
        track_ids: Optional Array[P] int track identity of each detection.
    """

    video: str
    frame: int
    boxes_xyxy: np.ndarray
    scores: np.ndarray
    classes: np.ndarray
    track_ids: np.ndarray | None = None

    def __post_init__(self) -> None:
        where = f"video {self.video!r} frame {self.frame}"
        self.frame = int(self.frame)
        self.boxes_xyxy = _array(self.boxes_xyxy, np.float64, (4,), None, "predicted boxes_xyxy", where)
        n = len(self.boxes_xyxy)
        self.scores = _array(self.scores, np.float64, (), n, "predicted scores", where)
        self.classes = _array(self.classes, np.int64, (), n, "predicted classes", where)
        if self.track_ids is not None:
            self.track_ids = _array(self.track_ids, np.int64, (), n, "predicted track_ids", where)

    @property
    def key(self) -> tuple[str, int]:
        """(video, frame)."""
        return self.video, self.frame

    def above(self, conf_threshold: float) -> FramePredictions:
        """The detections with score >= `conf_threshold`."""
        keep = self.scores >= conf_threshold
        return FramePredictions(self.video, self.frame, self.boxes_xyxy[keep], self.scores[keep],
                                self.classes[keep], None if self.track_ids is None else self.track_ids[keep])


def empty_predictions(truth: FrameTruth) -> FramePredictions:
    """No detections on `truth`'s frame."""
    return FramePredictions(truth.video, truth.frame, np.zeros((0, 4)), np.zeros(0),
                            np.zeros(0, dtype=np.int64))


def pair_frames(truths: Sequence[FrameTruth],
                predictions: Iterable[FramePredictions]) -> list[tuple[FrameTruth, FramePredictions]]:
    """Pair each scored frame with its predictions (none given = no detections).

    Raises:
        DataError: No scored frame, a frame given twice, or predictions for a frame that has no
            `FrameTruth` (so it is not scored and its detections would be silently dropped).
    """
    if not truths:
        raise DataError("no scored frames: the ground truth is empty")
    by_key: dict[tuple[str, int], FrameTruth] = {}
    for truth in truths:
        if truth.key in by_key:
            raise DataError(f"video {truth.video!r} frame {truth.frame}: ground truth given twice")
        by_key[truth.key] = truth
    preds: dict[tuple[str, int], FramePredictions] = {}
    for pred in predictions:
        if pred.key not in by_key:
            raise DataError(f"video {pred.video!r} frame {pred.frame}: predictions for a frame without"
                            " ground truth"
                            " (every scored frame needs a FrameTruth, empty when it has no target)")
        if pred.key in preds:
            raise DataError(f"video {pred.video!r} frame {pred.frame}: predictions given twice")
        preds[pred.key] = pred
    return [(t, preds[t.key] if t.key in preds else empty_predictions(t)) for t in truths]
