"""Per-frame detection files (jsonl, csv, MOT, AOT), written as frames arrive (`outputs_video`
writes the annotated video).

Every writer streams: a line (or JSON list entry) per frame, flushed as it goes, so a live source
of any length runs in constant memory and an interrupted run leaves a readable file (`close`
completes the AOT JSON list). Boxes are original-frame pixels.

- `jsonl`: one object per frame, `{"frame", "name", "boxes_xyxy", "scores", "classes", "track_ids"}`
  (`track_ids` only when tracking: -1 for a detection not yet in a confirmed track, a new object's
  first sighting; README, "What `detect` writes").
- `csv`: one row per detection, `frame,name,x1,y1,x2,y2,score,class,class_name,track_id`
  (track_id -1 without tracking); frames without detections have no row.
- `mot`: MOTChallenge results, `frame,id,bb_left,bb_top,bb_width,bb_height,conf,-1,-1,-1`,
  frame 1-based, id -1 without tracking.
- `aot`: the Airborne Object Tracking `results.json`, `[{"img_name", "detections": [{"x", "y",
  "w", "h", "s", "track_id", "n"}]}]`, (x, y) the box centre, `n` the class name; without
  tracking each detection's rank in its frame stands in for the track id.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .engine import FrameResult

FORMATS = ("jsonl", "csv", "mot", "aot")
SUFFIXES = {"jsonl": ".jsonl", "csv": ".csv", "mot": ".txt", "aot": ".json"}


class DetectionWriter(ABC):
    """Writes `FrameResult`s to `path` as they come; use as a context manager or call `close`.

    Attributes:
        header: Written before the first frame; footer: written by `close`.
        frames: Frames written so far.
    """

    header = ""
    footer = ""

    def __init__(self, path: str | Path, names: list[str]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.names = names
        self.frames = 0
        self.file: IO[str] = open(self.path, "w", encoding="utf-8", newline="")
        self.file.write(self.header)

    def write(self, result: FrameResult) -> None:
        """Write one frame's detections."""
        self.file.write(self.format(result))
        self.file.flush()
        self.frames += 1

    @abstractmethod
    def format(self, result: FrameResult) -> str:
        """One frame's text."""

    def close(self) -> None:
        if not self.file.closed:
            self.file.write(self.footer)
            self.file.close()

    def __enter__(self) -> DetectionWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def rows(result: FrameResult) -> list[tuple[list[float], float, int, int]]:
    """(box xyxy, score, class, track id or -1) per detection."""
    det = result.detections
    ids = result.track_ids if result.track_ids is not None else np.full(len(det), -1)
    return [(det.boxes_xyxy[i].tolist(), float(det.scores[i]), int(det.classes[i]), int(ids[i]))
            for i in range(len(det))]


class JsonlWriter(DetectionWriter):
    def format(self, result: FrameResult) -> str:
        det = result.detections
        entry = {"frame": result.index, "name": result.name,
                 "boxes_xyxy": [[round(v, 2) for v in box] for box in det.boxes_xyxy.tolist()],
                 "scores": [round(float(s), 5) for s in det.scores], "classes": det.classes.tolist()}
        if result.track_ids is not None:
            entry["track_ids"] = result.track_ids.tolist()
        return json.dumps(entry) + "\n"


class CsvWriter(DetectionWriter):
    header = "frame,name,x1,y1,x2,y2,score,class,class_name,track_id\n"

    def format(self, result: FrameResult) -> str:
        return "".join(f"{result.index},{result.name},{','.join(f'{v:.2f}' for v in box)},{score:.5f},{cls},"
                       f"{self.names[cls]},{track}\n" for box, score, cls, track in rows(result))


class MotWriter(DetectionWriter):
    def format(self, result: FrameResult) -> str:
        return "".join(f"{result.index + 1},{track},{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},{score:.5f},"
                       "-1,-1,-1\n" for (x1, y1, x2, y2), score, _, track in rows(result))


def aot_entry(img_name: str, boxes_xyxy: np.ndarray, scores: np.ndarray, classes: np.ndarray,
                 track_ids: np.ndarray, names: list[str]) -> dict[str, object]:
    """One image's entry of an AOT results.json: its detections as centre, size (pixels, 2 decimals),
    score, track id and class name.

    Args:
        boxes_xyxy: Array[D, 4] corners in pixels; scores, classes, track_ids: Array[D].
        names: Class names by index (an index without a name is written as its number).
    """
    detections = []
    for (x1, y1, x2, y2), score, cls, track in zip(boxes_xyxy, scores, classes, track_ids, strict=True):
        detections.append({"n": names[int(cls)] if 0 <= int(cls) < len(names) else str(int(cls)),
                           "x": round(float(x1 + x2) / 2, 2), "y": round(float(y1 + y2) / 2, 2),
                           "w": round(float(x2 - x1), 2), "h": round(float(y2 - y1), 2),
                           "s": float(score), "track_id": int(track)})
    return {"img_name": img_name, "detections": detections}


class AotWriter(DetectionWriter):
    header = "["
    footer = "\n]\n"

    def __init__(self, path: str | Path, names: list[str]) -> None:
        super().__init__(path, names)
        self.untracked = 0  # ids given so far to detections without a track

    def format(self, result: FrameResult) -> str:
        det = result.detections
        if result.track_ids is not None:
            tracks = result.track_ids
        else:  # untracked: every detection a track of its own, so no two share an id
            tracks = np.arange(self.untracked, self.untracked + len(det))
            self.untracked += len(det)
        entry = aot_entry(result.name, det.boxes_xyxy, det.scores, det.classes, tracks, self.names)
        return ("\n" if self.frames == 0 else ",\n") + json.dumps(entry)


WRITERS: dict[str, type[DetectionWriter]] = {"jsonl": JsonlWriter, "csv": CsvWriter, "mot": MotWriter,
                                             "aot": AotWriter}


def open_writer(fmt: str, out_dir: str | Path, name: str, names: list[str]) -> DetectionWriter:
    """The writer of format `fmt` (one of `FORMATS`) for source `name`: `<out_dir>/<name><suffix>`."""
    return WRITERS[fmt](Path(out_dir) / f"{name}{SUFFIXES[fmt]}", names)
