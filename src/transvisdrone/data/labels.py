"""Per-video box labels by 0-based frame index, and their validation against the video."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import DataError
from .issues import Issues

_NO_BOXES = np.zeros((0, 4), np.float32)
_NO_CLASSES = np.zeros(0, np.int64)


@dataclass
class Labels:
    """The boxes of one video.

    A frame is *labelled* when its boxes are known: it has an entry (possibly with no box), or the
    whole video is marked as known-empty (`rest_labelled`, a negative video). Frames without an
    entry in an annotated video are *unlabelled*: their boxes read as empty, but samplers and
    losses can tell them apart.

    Attributes:
        source: The label file (or other origin), used in messages.
        boxes: Frame -> Array[n, 4] float32 xyxy, original-frame pixels.
        classes: Frame -> Array[n] int64 class indices.
        origins: Frame -> where its entry came from (`file:line`), for messages.
        attributes: Frame -> name -> Array[n] per-box extras (e.g. AOT range, track ids).
        rest_labelled: Frames without an entry hold no target (True) or are unannotated (False).
        num_clipped: Boxes that reached past the frame border and were clipped to it.
    """

    source: str
    boxes: dict[int, np.ndarray] = field(default_factory=dict)
    classes: dict[int, np.ndarray] = field(default_factory=dict)
    origins: dict[int, str] = field(default_factory=dict)
    attributes: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    rest_labelled: bool = False
    num_clipped: int = 0

    @classmethod
    def negative(cls, source: str) -> Labels:
        """No target in any frame (e.g. an empty label file)."""
        return cls(source, rest_labelled=True)

    @classmethod
    def unlabelled(cls, source: str) -> Labels:
        """Nothing is known about any frame."""
        return cls(source, rest_labelled=False)

    def add(
        self,
        frame: int,
        boxes_xyxy: np.ndarray,
        classes: np.ndarray,
        origin: str | None = None,
        attributes: dict[str, np.ndarray] | None = None,
    ) -> None:
        """Set the entry of `frame`; a second entry for one frame is an error naming both places."""
        if frame in self.boxes:
            raise DataError(
                f"{origin or self.source}: frame {frame} appears twice (first at {self.where(frame)})"
            )
        self.boxes[frame] = np.asarray(boxes_xyxy, np.float32).reshape(-1, 4)
        self.classes[frame] = np.asarray(classes, np.int64).reshape(-1)
        if origin is not None:
            self.origins[frame] = origin
        if attributes:
            self.attributes[frame] = attributes

    def get(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """(Array[n, 4] float32 xyxy px, Array[n] int64) of `frame`; empty where it has no entry."""
        return self.boxes.get(frame, _NO_BOXES), self.classes.get(frame, _NO_CLASSES)

    def is_labelled(self, frame: int) -> bool:
        return frame in self.boxes or self.rest_labelled

    def where(self, frame: int) -> str:
        """Where the entry of `frame` came from (`file:line`), else the labels' source."""
        return self.origins.get(frame, self.source)

    def drop(self, frame: int) -> None:
        """Forget `frame`'s entry: it becomes unlabelled (or known-empty in a negative video)."""
        for table in (self.boxes, self.classes, self.origins, self.attributes):
            table.pop(frame, None)

    @property
    def num_boxes(self) -> int:
        return sum(len(b) for b in self.boxes.values())


def _frame_problem(
    labels: Labels, frame: int, num_frames: int, frame_size: tuple[int, int], num_classes: int
) -> str | None:
    """What is wrong with one frame's entry (after clipping its boxes in place), or None."""
    if not 0 <= frame < num_frames:
        return f"frame {frame} is beyond the video ({num_frames} frames, 0-based)"
    boxes, classes = labels.boxes[frame], labels.classes[frame]
    if len(classes) and (classes.min() < 0 or classes.max() >= num_classes):
        return f"frame {frame}: class {int(classes.max())} out of range for {num_classes} class name(s)"
    h, w = frame_size
    clipped = boxes.copy()
    clipped[:, [0, 2]] = clipped[:, [0, 2]].clip(0, w)
    clipped[:, [1, 3]] = clipped[:, [1, 3]].clip(0, h)
    for k, (raw, box) in enumerate(zip(boxes, clipped, strict=True)):
        if raw[2] <= raw[0] or raw[3] <= raw[1]:
            return f"frame {frame}: box {k + 1} {raw.tolist()} has zero area"
        if box[2] <= box[0] or box[3] <= box[1]:
            return f"frame {frame}: box {k + 1} {raw.tolist()} lies wholly outside the {w}x{h} frame"
    labels.num_clipped += int((clipped != boxes).any(axis=1).sum())
    labels.boxes[frame] = clipped
    return None


def validate_labels(
    labels: Labels, num_frames: int, frame_size: tuple[int, int], num_classes: int, issues: Issues
) -> Labels:
    """Check `labels` against its video, in place: boxes past the border are clipped; an entry
    beyond the video, with a zero-area or wholly outside box, or a class outside `num_classes` is
    reported to `issues` naming file, line and frame (and, when skipping, dropped).

    Args:
        labels: The labels to check.
        num_frames: Frames in the video.
        frame_size: (height, width) of the video, px.
        num_classes: Number of class names of the dataset.
        issues: Raises or collects the problems.
    """
    for frame in sorted(labels.boxes):
        problem = _frame_problem(labels, frame, num_frames, frame_size, num_classes)
        if problem is not None:
            issues.report(DataError(f"{labels.where(frame)}: {problem}"))
            labels.drop(frame)
    return labels
