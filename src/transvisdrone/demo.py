"""The demo: a detector streaming over real drone video, scored against its labels.

Two short clips ship with the package (`assets/demo/`, CC0, see its README): the first
validation-split video of each camera of the Svanström drone-detection dataset, one thermal
(320x256) and one visible (640x512), 10 s each, with their boxes in the Dogfight/NPS format.
Neither was trained on. Each clip is streamed frame by frame with tracking, as `detect` runs, and written
as an annotated mp4, its detections (jsonl) and a contact sheet of frames with the detections
(coloured by track) and the labelled boxes (white), with a legend saying so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import islice
from pathlib import Path

import cv2
import numpy as np

from .api import Detector
from .data.formats.dogfight import read_dogfight
from .inference.scale_choice import AUTO, TileScale
from .metrics.evaluate import evaluate
from .metrics.frames import FramePredictions, FrameTruth
from .stream.engine import FrameResult
from .stream.sources import FrameSource
from .stream.video_writer import AnnotatedVideo, draw_detections, track_color
from .stream.writers import open_writer

DEMO_DIR = Path(__file__).parent / "assets" / "demo"
DEMO_CLIPS = ("IR_DRONE_011", "V_DRONE_011")


@dataclass
class ClipRun:
    """One streamed clip: its detections, its labelled boxes (None without labels) and a few frames.

    Attributes:
        predictions: One per frame. truths: One per labelled frame, or None.
        sheet: Up to 4 frames, evenly spaced, with detections and labels drawn (BGR).
        video: The annotated mp4 written.
    """

    name: str
    predictions: list[FramePredictions]
    truths: list[FrameTruth] | None
    sheet: list[np.ndarray]
    video: Path


def demo_sources() -> list[tuple[Path, Path]]:
    """(video, labels) of the shipped demo clips."""
    return [(DEMO_DIR / f"{name}.mp4", DEMO_DIR / f"{name}.txt") for name in DEMO_CLIPS]


def _draw_truth(image: np.ndarray, boxes_xyxy: np.ndarray) -> np.ndarray:
    for x1, y1, x2, y2 in boxes_xyxy:
        cv2.rectangle(image, (int(x1) - 2, int(y1) - 2), (int(x2) + 2, int(y2) + 2), (255, 255, 255), 1, cv2.LINE_AA)
    return image


def run_clip(detector: Detector, source: str | int | Path | FrameSource, name: str, labels: Path | None, out: Path,
             img_size: int | None, conf: float, max_frames: int | None = None,
             on_frame: Callable[[], None] | None = None, tile_scale: TileScale = AUTO) -> ClipRun:
    """Stream `source` through `detector` with tracking, writing `<out>/<name>.mp4` and `.jsonl`.

    Args:
        labels: The clip's Dogfight/NPS label file, to score against and draw (None: no scoring).
        img_size, tile_scale: As for `Detector.stream` (None: the weights' own size, in tiles at their scale).
        max_frames: Stop after this many frames. on_frame: Called after each frame (progress).
    """
    truth = read_dogfight(labels) if labels is not None else None
    video = AnnotatedVideo(out / f"{name}.mp4", 30.0, detector.cfg.names)
    writer = open_writer("jsonl", out, name, detector.cfg.names)
    predictions: list[FramePredictions] = []
    frames: list[FrameResult] = []
    try:
        results = detector.stream(source, img_size=img_size, conf=conf, track=True, tile_scale=tile_scale)
        for result in islice(results, max_frames):
            video.write(result)
            writer.write(result)
            det = result.detections
            predictions.append(FramePredictions(name, result.index, det.boxes_xyxy, det.scores, det.classes))
            frames.append(result)
            if on_frame is not None:
                on_frame()
    finally:
        video.close()
        writer.close()
    truths = None
    if truth is not None:
        truths = [FrameTruth(name, p.frame, *truth.get(p.frame)) for p in predictions if truth.is_labelled(p.frame)]
    picks = sorted({round(i * (len(frames) - 1) / 3) for i in range(4)}) if frames else []
    sheet = []
    for i in picks:
        image = draw_detections(frames[i].image, frames[i], detector.cfg.names)
        sheet.append(_draw_truth(image, truth.get(frames[i].index)[0]) if truth is not None else image)
    return ClipRun(name, predictions, truths, sheet, video.path)


def clip_metrics(run: ClipRun) -> dict[str, float | int] | None:
    """AP50, precision and recall (at the best F1) of a scored clip, or None without labels."""
    if not run.truths:
        return None
    m = evaluate(run.truths, run.predictions)
    return {"ap50": m.ap50, "precision": m.precision, "recall": m.recall, "targets": m.targets}


LEGEND_HEIGHT = 24


def legend(width: int) -> np.ndarray:
    """A `LEGEND_HEIGHT` x `width` BGR strip: a white box is a labelled drone, a coloured box a detection
    (one colour per track, with its score and track id)."""
    strip = np.zeros((LEGEND_HEIGHT, width, 3), np.uint8)
    cv2.rectangle(strip, (6, 6), (18, 18), (255, 255, 255), 1, cv2.LINE_AA)
    font = (cv2.FONT_HERSHEY_SIMPLEX, 0.45)
    cv2.putText(strip, "label", (24, 17), *font, (255, 255, 255), 1, cv2.LINE_AA)
    for k in range(3):
        cv2.rectangle(strip, (80 + 16 * k, 6), (92 + 16 * k, 18), track_color(k + 1), 1, cv2.LINE_AA)
    cv2.putText(strip, "detection (score #track), one colour per track", (132, 17), *font, (255, 255, 255), 1,
                cv2.LINE_AA)
    return strip


def contact_sheet(runs: list[ClipRun], path: Path, tile_width: int = 320) -> Path:
    """A PNG of each clip's sheet frames side by side, one row per clip, titled with the clip's name, above
    a `legend`."""
    rows = []
    for run in runs:
        tiles = [cv2.resize(f, (tile_width, round(f.shape[0] * tile_width / f.shape[1]))) for f in run.sheet]
        height = max(t.shape[0] for t in tiles)
        tiles = [cv2.copyMakeBorder(t, 0, height - t.shape[0], 0, 0, cv2.BORDER_CONSTANT) for t in tiles]
        row = np.hstack(tiles)
        title = np.zeros((24, row.shape[1], 3), np.uint8)
        cv2.putText(title, run.name, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.vstack([title, row]))
    width = max(r.shape[1] for r in rows)
    sheet = np.vstack([cv2.copyMakeBorder(r, 0, 0, 0, width - r.shape[1], cv2.BORDER_CONSTANT) for r in rows]
                      + [legend(width)])
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), sheet)
    return path
