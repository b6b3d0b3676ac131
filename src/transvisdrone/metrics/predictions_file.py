"""`predictions.json`: detections and the ground truth of every scored frame, so a run can be
re-scored (or scored by other tools) without the model.

Format (UTF-8 JSON; gzip-compressed when the name ends in `.gz`)::

    {
      "format": "transvisdrone-predictions",
      "version": 1,
      "fps": {"Clip_041": 30.0},                        # optional, per video (for encounter_rate)
      "frames": [                                       # one entry per scored frame
        {"video": "Clip_041", "frame": 12,
         "boxes_xyxy": [[x1, y1, x2, y2], ...],         # detections, original-frame pixels
         "scores": [0.91, ...], "classes": [0, ...],
         "track_ids": [3, ...],                         # optional
         "gt_boxes_xyxy": [[x1, y1, x2, y2], ...],      # targets, original-frame pixels
         "gt_classes": [0, ...],
         "gt_target_ids": [1, ...]}                     # optional
      ]
    }

Every scored frame appears once, with empty lists when it has no detection or no target: the
list of frames is what fixes the FPPI denominator.
"""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from ..errors import DataError
from ..json_file import read_json
from .evaluate import Metrics, evaluate
from .frames import FramePredictions, FrameTruth, pair_frames
from .match import MAX_BOXES_PER_FRAME

__all__ = ["PredictionsFile", "frame_entry", "frame_from_entry", "read_predictions_file", "score_predictions_file",
           "write_predictions_file"]

FORMAT = "transvisdrone-predictions"
VERSION = 1


@dataclass
class PredictionsFile:
    """The contents of a predictions file: scored frames, their detections, fps per video."""

    truths: list[FrameTruth]
    predictions: list[FramePredictions]
    fps: dict[str, float]


def _open(path: Path, mode: str) -> IO[str]:
    if path.suffix == ".gz":
        return gzip.open(path, mode + "t", encoding="utf-8")
    return open(path, mode, encoding="utf-8")


def frame_entry(truth: FrameTruth, pred: FramePredictions) -> dict[str, object]:
    """One scored frame as its `frames` entry (see the module docstring); `frame_from_entry` reads it back."""
    entry: dict[str, object] = {"video": truth.video, "frame": truth.frame,
                                "boxes_xyxy": pred.boxes_xyxy.tolist(), "scores": pred.scores.tolist(),
                                "classes": pred.classes.tolist()}
    if pred.track_ids is not None:
        entry["track_ids"] = pred.track_ids.tolist()
    entry["gt_boxes_xyxy"] = truth.boxes_xyxy.tolist()
    entry["gt_classes"] = truth.classes.tolist()
    if truth.target_ids is not None:
        entry["gt_target_ids"] = truth.target_ids.tolist()
    return entry


def write_predictions_file(path: str | Path, truths: Sequence[FrameTruth],
                           predictions: Iterable[FramePredictions],
                           fps: Mapping[str, float] | None = None) -> Path:
    """Write the scored frames with their detections (see the module docstring for the format).

    Args:
        path: Output file; parent folders are created.
        truths: One per scored frame.
        predictions: At most one per scored frame (a missing one is written as no detection).
        fps: Optional frame rate per video.

    Returns:
        The path written.
    """
    frames = [frame_entry(truth, pred) for truth, pred in pair_frames(truths, predictions)]
    document: dict[str, object] = {"format": FORMAT, "version": VERSION}
    if fps:
        document["fps"] = {video: float(rate) for video, rate in fps.items()}
    document["frames"] = frames
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _open(path, "w") as file:
        json.dump(document, file)
    return path


def _load(path: Path) -> dict:
    """The file's top-level object, checked for format and version."""
    document = read_json(path, "predictions")
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise DataError(f"{path}: not a predictions file (expected an object with \"format\": \"{FORMAT}\")")
    if document.get("version") != VERSION:
        raise DataError(f"{path}: predictions file version {document.get('version')!r}, this reader"
                        f" knows {VERSION}")
    if not isinstance(document.get("frames"), list):
        raise DataError(f"{path}: \"frames\" must be a list")
    return document


def frame_from_entry(entry: object, where: str) -> tuple[FrameTruth, FramePredictions]:
    """One `frames` entry as (truth, predictions).

    Raises:
        DataError: A malformed entry, named by `where`.
    """
    required = ("video", "frame", "boxes_xyxy", "scores", "classes", "gt_boxes_xyxy", "gt_classes")
    if not isinstance(entry, dict):
        raise DataError(f"{where}: expected an object")
    missing = [k for k in required if k not in entry]
    if missing:
        raise DataError(f"{where}: missing {', '.join(missing)}")
    try:
        video, frame = str(entry["video"]), int(entry["frame"])
        truth = FrameTruth(video, frame, entry["gt_boxes_xyxy"], entry["gt_classes"],
                           entry.get("gt_target_ids"))
        pred = FramePredictions(video, frame, entry["boxes_xyxy"], entry["scores"], entry["classes"],
                                entry.get("track_ids"))
    except (TypeError, ValueError, DataError) as err:
        raise DataError(f"{where}: {err}") from err
    if max(len(truth.boxes_xyxy), len(pred.boxes_xyxy)) > MAX_BOXES_PER_FRAME:
        raise DataError(f"{where}: {len(pred.boxes_xyxy)} detections and {len(truth.boxes_xyxy)} targets in one "
                        f"frame, over the {MAX_BOXES_PER_FRAME} of each a frame may hold")
    return truth, pred


def read_predictions_file(path: str | Path) -> PredictionsFile:
    """Read a predictions file.

    Raises:
        DataError: Missing or unreadable file, invalid JSON, or a malformed entry (the message
            names the file and the entry's index).
    """
    path = Path(path)
    document = _load(path)
    truths, predictions = [], []
    for i, entry in enumerate(document["frames"]):
        truth, pred = frame_from_entry(entry, f"{path}: frames[{i}]")
        truths.append(truth)
        predictions.append(pred)
    fps = document.get("fps", {})
    if not isinstance(fps, dict):
        raise DataError(f"{path}: \"fps\" must be an object mapping video names to frame rates")
    try:
        pair_frames(truths, predictions)  # duplicates name their frame
        return PredictionsFile(truths, predictions, {str(k): float(v) for k, v in fps.items()})
    except (TypeError, ValueError, DataError) as err:
        raise DataError(f"{path}: {err}") from err


def score_predictions_file(path: str | Path, iou_threshold: float = 0.5) -> Metrics:
    """Re-score a predictions file: `evaluate` on its frames."""
    contents = read_predictions_file(path)
    return evaluate(contents.truths, contents.predictions, iou_threshold)
