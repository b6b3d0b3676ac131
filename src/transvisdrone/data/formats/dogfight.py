"""Dogfight / NPS "clean" annotations: one text file per video, one line per frame with a target.

    frame,n,x1,y1,x2,y2[,x1,y1,x2,y2 ...]

`frame` is 0-based (0 = first decoded frame), `n` the number of boxes, then `n` boxes as absolute
pixel corners. Frames with no target are left out, so in an annotated video a frame without a
line is known to be empty. The file of `NAME.mp4` (or of frame folder `NAME/`) is `NAME.txt`
beside it; an empty file marks a video with no target in any frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import DataError
from ..labels import Labels

DOGFIGHT_LABEL_SUFFIX = ".txt"


def dogfight_label_path(video: Path, suffix: str = DOGFIGHT_LABEL_SUFFIX) -> Path:
    """`NAME + suffix` (by default `NAME.txt`) beside video file `NAME.mp4` or frame folder `NAME/`."""
    stem = video.stem if video.is_file() else video.name
    return video.parent / f"{stem}{suffix}"


def _parse_line(path: Path, number: int, line: str) -> tuple[int, np.ndarray]:
    where = f"{path}:{number}"
    try:
        values = [float(v) for v in line.split(",")]
    except ValueError:
        raise DataError(
            f"{where}: expected comma-separated numbers 'frame,n,x1,y1,x2,y2,...', got {line[:60]!r}"
        ) from None
    if len(values) < 2 or values[0] != int(values[0]) or values[1] != int(values[1]):
        raise DataError(f"{where}: expected an integer frame and box count first, got {line[:60]!r}")
    frame, n = int(values[0]), int(values[1])
    if frame < 0 or n < 0:
        raise DataError(f"{where}: frame and box count must be >= 0, got frame {frame}, n {n}")
    if len(values) != 2 + 4 * n:
        raise DataError(f"{where}: n = {n} boxes needs {2 + 4 * n} values, got {len(values)}")
    return frame, np.asarray(values[2:], np.float32).reshape(n, 4)


def read_dogfight(path: str | Path, class_index: int = 0) -> Labels:
    """Parse a Dogfight/NPS annotation file; an empty file gives a negative video.

    Args:
        path: The annotation file.
        class_index: Class of every box (the format has no class column).

    Returns:
        Labels with one entry per line: boxes xyxy in original-frame pixels (not yet clipped),
        class `class_index`, frames without a line known to be empty.

    Raises:
        DataError: The file is missing or a line is malformed or repeats a frame (names file:line).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: label file not found")
    labels = Labels(str(path), rest_labelled=True)
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.strip()
        if not line:
            continue
        frame, boxes = _parse_line(path, number, line)
        labels.add(frame, boxes, np.full(len(boxes), class_index, np.int64), origin=f"{path}:{number}")
    return labels


def write_dogfight(path: str | Path, boxes_by_frame: dict[int, np.ndarray]) -> None:
    """Write Array[n, 4] xyxy pixel boxes by frame in the Dogfight format (frames without a box left out)."""
    lines = []
    for frame in sorted(boxes_by_frame):
        boxes = np.asarray(boxes_by_frame[frame]).reshape(-1, 4)
        if len(boxes):
            coords = ",".join(str(int(round(v))) for v in boxes.reshape(-1))
            lines.append(f"{frame},{len(boxes)},{coords}")
    Path(path).write_text("".join(line + "\n" for line in lines))
