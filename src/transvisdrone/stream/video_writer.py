"""Annotated video: each frame with its boxes, class names, scores and track ids drawn, written to an mp4
as frames arrive."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from .writers import rows

if TYPE_CHECKING:
    from .engine import FrameResult


def track_color(key: int) -> tuple[int, int, int]:
    """A stable, distinct BGR colour per track id (or class)."""
    hue = (key * 47) % 180
    bgr = cv2.cvtColor(np.uint8([[[hue, 220, 255]]]), cv2.COLOR_HSV2BGR)[0, 0]
    return int(bgr[0]), int(bgr[1]), int(bgr[2])


def draw_detections(image: np.ndarray, result: FrameResult, names: list[str]) -> np.ndarray:
    """A copy of the BGR `image` with boxes, class names, scores and track ids drawn."""
    out = image.copy()
    thickness = max(1, round(max(out.shape[:2]) / 640))
    for (x1, y1, x2, y2), score, cls, track in rows(result):
        color = track_color(track if track >= 0 else cls)
        p1, p2 = (int(x1), int(y1)), (int(round(x2)), int(round(y2)))
        cv2.rectangle(out, p1, p2, color, thickness, cv2.LINE_AA)
        label = f"{names[cls]} {score:.2f}" + (f" #{track}" if track >= 0 else "")
        cv2.putText(out, label, (p1[0], max(p1[1] - 4, 10)), cv2.FONT_HERSHEY_SIMPLEX, 0.4 * thickness, color,
                    thickness, cv2.LINE_AA)
    return out


class AnnotatedVideo:
    """An mp4 (`mp4v`) of the frames with their detections drawn, opened at the first frame's size."""

    def __init__(self, path: str | Path, fps: float, names: list[str]) -> None:
        self.path, self.fps, self.names = Path(path), fps, names
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer: cv2.VideoWriter | None = None

    def write(self, result: FrameResult) -> None:
        image = draw_detections(result.image, result, self.names)
        if self.writer is None:
            size = (image.shape[1], image.shape[0])
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, size)
        self.writer.write(image)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
