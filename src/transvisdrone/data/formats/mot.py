"""MOT Challenge ground truth: `SEQ/gt/gt.txt` with frames in `SEQ/img1/`.

Lines are `frame,id,x,y,w,h,conf,cls,vis` with 1-based frames and (x, y) the top-left corner in
pixels. Rows with conf 0 are MOT's "ignore" entries and are skipped; the annotation is exhaustive,
so a frame without a row holds no target. With one class name every object is class 0, otherwise
class = cls - 1 (MOT classes start at 1).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from ...errors import DataError
from ..labels import Labels


def mot_paths(sequence: Path) -> tuple[Path, Path]:
    """(frame folder, gt file) of a MOT sequence folder."""
    return sequence / "img1", sequence / "gt" / "gt.txt"


def _row(path: Path, number: int, line: str) -> list[float]:
    try:
        values = [float(v) for v in line.split(",")]
    except ValueError:
        values = []
    if len(values) < 6:
        raise DataError(f"{path}:{number}: expected 'frame,id,x,y,w,h,conf,cls,vis', got {line[:60]!r}")
    if values[0] < 1 or values[0] != int(values[0]):
        raise DataError(
            f"{path}:{number}: frame must be an integer >= 1 (MOT frames are 1-based), got {values[0]:g}"
        )
    return values


def read_mot(path: str | Path, num_classes: int) -> Labels:
    """Parse a MOT `gt.txt` into Labels by 0-based frame, with per-box `track_id` and `visibility`."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: label file not found")
    rows: dict[int, list[tuple[list[float], int]]] = defaultdict(list)
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        values = _row(path, number, line)
        if len(values) > 6 and values[6] == 0:
            continue
        rows[int(values[0]) - 1].append((values, number))
    labels = Labels(str(path), rest_labelled=True)
    for frame in sorted(rows):
        table = np.asarray([v[:9] + [1.0] * (9 - len(v[:9])) for v, _ in rows[frame]], np.float64)
        x, y, w, h = table[:, 2], table[:, 3], table[:, 4], table[:, 5]
        classes = np.zeros(len(table), np.int64) if num_classes == 1 else table[:, 7].astype(np.int64) - 1
        first_line = rows[frame][0][1]
        labels.add(
            frame,
            np.stack([x, y, x + w, y + h], axis=1),
            classes,
            origin=f"{path}:{first_line}",
            attributes={"track_id": table[:, 1].astype(np.int64), "visibility": table[:, 8]},
        )
    return labels
