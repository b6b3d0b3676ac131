"""The per-frame YOLO layout the authors used: frames `Clip_{id}_{frame:05d}.png`, each with a
label file of the same stem holding lines `cls cx cy w h` (normalised to the frame size).

Frames are grouped into videos by the stem without its trailing `_{frame}` number. A label file
sits beside its image, or in the parallel `labels/` folder of an `images/` folder (YOLOv5's
convention). A frame without a label file holds no target (YOLOv5's background images), but a
video without any label file is treated as having no labels at all.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import numpy as np

from ...errors import DataError
from ..labels import Labels
from ..readers import frame_number

_STEM = re.compile(r"^(?P<video>.+)_(?P<frame>\d+)$")


def yolo_label_path(image: Path) -> Path:
    """The label file of `image`: beside it, else under `labels/` in place of the last `images/`."""
    beside = image.with_suffix(".txt")
    parts = image.parts
    if beside.is_file() or "images" not in parts:
        return beside
    i = len(parts) - 1 - parts[::-1].index("images")
    return Path(*parts[:i], "labels", *parts[i + 1 :]).with_suffix(".txt")


def group_frames(images: list[Path]) -> dict[str, list[Path]]:
    """Video name -> its frame files sorted by frame number (`Clip_001_00042.png` is video `Clip_001`)."""
    videos: dict[str, list[Path]] = defaultdict(list)
    for image in images:
        match = _STEM.match(image.stem)
        if match is None:
            raise DataError(
                f"{image}: expected a name like NAME_00042{image.suffix} (video name, frame number)"
            )
        videos[match["video"]].append(image)
    return {name: sorted(paths, key=frame_number) for name, paths in sorted(videos.items())}


def read_yolo_file(path: Path, frame_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """One YOLO label file as (Array[n, 4] float32 xyxy pixels, Array[n] int64 classes).

    Raises:
        DataError: A line is not five numbers, or has a negative or non-integer class (names file:line).
    """
    h, w = frame_size
    rows: list[list[float]] = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            values = []
        if len(values) != 5 or values[0] < 0 or values[0] != int(values[0]):
            raise DataError(
                f"{path}:{number}: expected 'cls cx cy w h' (integer class, normalised box), "
                f"got {line[:60]!r}"
            )
        rows.append(values)
    table = np.asarray(rows, np.float64).reshape(-1, 5)
    cx, cy, bw, bh = table[:, 1] * w, table[:, 2] * h, table[:, 3] * w, table[:, 4] * h
    boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
    return boxes.astype(np.float32), table[:, 0].astype(np.int64)


def read_yolo_labels(name: str, frames: list[Path], frame_size: tuple[int, int]) -> Labels | None:
    """Labels of one video's frame files, or None when not one frame has a label file.

    Args:
        name: Video name, for messages.
        frames: The video's frame files in order (index = position).
        frame_size: (height, width) of the frames, px, to undo the normalisation.
    """
    labels = Labels(f"{name} (YOLO labels)", rest_labelled=True)
    for index, image in enumerate(frames):
        path = yolo_label_path(image)
        if path.is_file():
            boxes, classes = read_yolo_file(path, frame_size)
            labels.add(index, boxes, classes, origin=str(path))
    return labels if labels.boxes else None
