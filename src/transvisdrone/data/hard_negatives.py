"""Hard negatives: drone-free frames on which a detector raised a false alarm, mined from a
predictions file and drawn more often in training.

Mining reads the `predictions.json` that `transvisdrone val --split train` writes, keeps every
scored frame without a target whose best detection reaches a confidence, and lists it with its
neighbours (`with_neighbours`, within `radius` frames: neighbouring frames of a video are near duplicates, so they
are as hard). The list is a CSV file, one row per frame::

    video,frame,score
    ir/IR_BIRD_001,120,0.612

`score` is the best detection score of the mined frame the row belongs to. Training
(`data.hard_negatives: FILE`) takes `data.hard_negative_share` of its negative draws from the listed
frames that are known negatives of its split (`hard_negative_rows`).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..metrics.predictions_file import PredictionsFile
from .video import Video

HEADER = ("video", "frame", "score")


@dataclass(frozen=True)
class HardNegative:
    """One listed frame: `video` name, 0-based `frame`, best detection `score` of its mined frame."""

    video: str
    frame: int
    score: float


def mine_hard_negatives(predictions: PredictionsFile, conf: float) -> list[HardNegative]:
    """Target-free scored frames whose best detection scores at least `conf`, sorted by video and frame."""
    rows = [
        HardNegative(truth.video, truth.frame, float(pred.scores.max()))
        for truth, pred in zip(predictions.truths, predictions.predictions, strict=True)
        if not len(truth.boxes_xyxy) and len(pred.scores) and pred.scores.max() >= conf
    ]
    return sorted(rows, key=lambda r: (r.video, r.frame))


def with_neighbours(rows: list[HardNegative], radius: int) -> list[HardNegative]:
    """`rows` and the frames within `radius` of each (a frame reached twice keeps the higher score).

    Returns:
        Rows sorted by video and frame; frames before 0 are left out (those past a video's end are
        dropped when training matches the list to its videos).
    """
    if radius < 0:
        raise ValueError(f"radius must be >= 0, got {radius}")
    best: dict[tuple[str, int], float] = {}
    for row in rows:
        for frame in range(max(0, row.frame - radius), row.frame + radius + 1):
            key = (row.video, frame)
            best[key] = max(best.get(key, 0.0), row.score)
    return [HardNegative(video, frame, score) for (video, frame), score in sorted(best.items())]


def write_hard_negatives(path: str | Path, rows: list[HardNegative]) -> Path:
    """Write `rows` as the CSV list described in the module docstring; parent folders are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as file:
        writer = csv.writer(file)
        writer.writerow(HEADER)
        writer.writerows((r.video, r.frame, f"{r.score:.4f}") for r in rows)
    return path


def read_hard_negatives(path: str | Path) -> list[HardNegative]:
    """Read a hard-negative list.

    Raises:
        DataError: Missing file, wrong header, or a malformed row (the message names file and line).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such hard-negative list")
    with open(path, newline="", encoding="utf-8") as file:
        lines = list(csv.reader(file))
    if not lines or tuple(c.strip() for c in lines[0]) != HEADER:
        raise DataError(f"{path}: line 1: expected the header {','.join(HEADER)}")
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        if not line:
            continue
        try:
            video, frame, score = line
            rows.append(HardNegative(video.strip(), int(frame), float(score)))
        except ValueError:
            raise DataError(f"{path}: line {number}: expected video,frame,score, got {','.join(line)!r}") from None
        if rows[-1].frame < 0:
            raise DataError(f"{path}: line {number}: frame must be >= 0, got {rows[-1].frame}")
    return rows


def hard_negative_rows(path: str | Path, videos: list[Video], negative: np.ndarray) -> np.ndarray:
    """The listed frames of `path` that are among a split's known negatives.

    Args:
        path: A hard-negative list.
        videos: The split's videos (row video indices refer to this list).
        negative: Array[n, 2] int64 (video index, frame): the split's negative pool.

    Returns:
        Array[m, 2] int64 rows of `negative` that the list names.

    Raises:
        DataError: A listed video is not in the split, or no listed frame is a negative of it.
    """
    listed = read_hard_negatives(path)
    index = {video.name: v for v, video in enumerate(videos)}
    unknown = sorted({r.video for r in listed} - index.keys())
    if unknown:
        raise DataError(f"{path}: {len(unknown)} listed video(s) are not in the training split, e.g. {unknown[0]!r}")
    wanted = {(index[r.video], r.frame) for r in listed}
    keep = np.array([(int(v), int(f)) in wanted for v, f in negative], bool)
    if not keep.any():
        raise DataError(f"{path}: none of its {len(listed)} frames is a known drone-free frame of the training split")
    return negative[keep]
