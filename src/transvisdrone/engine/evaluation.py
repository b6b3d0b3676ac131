"""Evaluation over the videos of a split: the detector on each scored frame's causal clip.

Frames are read in order. Each frame's backbone + neck features are computed once, kept only
while a pending clip still needs them, and reused by every clip they appear in; the temporal
blocks, head and NMS run for the scored frames only. Frame f is scored on
`clip_indices(f, T, 1)`, the clip training and `Detector.predict` use. A detector with a
`verifier` rescores each scored frame's detections from crops of that clip's frames (frames of a
shrunk cache resized back to the source size first, so they keep only the cache's detail).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from ..api import Detector
from ..data.clips import clip_indices, eval_frames
from ..data.video import Video
from ..errors import ConfigError, DataError
from ..inference.clip_runner import ClipRunner, InferenceSettings
from ..inference.postprocess import Detections
from ..inference.scale_choice import AUTO, choose_tile_scale
from ..inference.tiles import plan_tiles
from ..inference.video_scoring import score_video
from ..metrics.frames import FramePredictions, FrameTruth

__all__ = ["EvalResult", "detect_video", "eval_settings", "evaluate_videos", "scored_frames"]


def eval_settings(**overrides: object) -> InferenceSettings:
    """The settings of an evaluation: `InferenceSettings` with a score threshold of 0.001 and NMS IoU
    0.6 (YOLOv5's val: the precision-recall curve reaches high recall) and tiles at the weights' scale
    (`tile_scale="auto"`), updated by `overrides`."""
    return InferenceSettings(**{"conf": 0.001, "iou": 0.6, "tile_scale": AUTO, **overrides})


@dataclass
class EvalResult:
    """Ground truth and detections of every scored frame, with timing.

    Attributes:
        truths: One per scored frame.
        predictions: One per scored frame, boxes in original-frame pixels.
        fps: Frame rate per video name (videos whose reader knows it).
        seconds: Wall time of reading, inference and postprocessing.
        frames_processed: Frames read and run through backbone + neck.
        unlabelled_skipped: Frames of interest on the `every` grid left out for lack of labels.
    """

    truths: list[FrameTruth]
    predictions: list[FramePredictions]
    fps: dict[str, float]
    seconds: float
    frames_processed: int
    unlabelled_skipped: int

    @property
    def scored_per_second(self) -> float:
        """Scored frames per second of wall time."""
        return len(self.truths) / self.seconds if self.seconds > 0 else 0.0

    @property
    def processed_per_second(self) -> float:
        """Frames through backbone + neck per second of wall time."""
        return self.frames_processed / self.seconds if self.seconds > 0 else 0.0


def scored_frames(video: Video, every: int = 1) -> list[int]:
    """The labelled frames of interest with `frame % every == 0` (unlabelled ones cannot be scored)."""
    return [f for f in eval_frames(video, every) if video.is_labelled(f)]


def _read(video: Video, index: int) -> np.ndarray:
    """Frame `index` of `video`, checked against the size its reader declares (the letterbox
    resizes it, so a frame from a shrunk cache works as well as the source frame)."""
    frame = video.frame(index)
    expected = tuple(video.reader.stored_size)
    if frame.shape[:2] != expected:
        raise DataError(f"video {video.name!r} frame {index}: size {frame.shape[:2]},"
                        f" expected {expected}")
    return frame


@torch.inference_mode()
def detect_video(detector: Detector, video: Video, frames: Sequence[int],
                 settings: InferenceSettings | None = None, on_scored: Callable[[int], None] | None = None
                 ) -> tuple[list[Detections], int]:
    """Detections of `frames` of one video, each on its causal clip, with cached per-frame features
    (`inference.video_scoring.score_video`), in tiles at `settings.tile_scale` (`"auto"`: the
    weights' scale for the video's kind of camera, told by the first frame read).

    Args:
        detector: The model (eval mode), its device and optional verifier.
        video: The video; frames are read in increasing order, each at most once.
        frames: Scored frames, increasing.
        settings: Input size, thresholds, batch size and tiling (default `eval_settings()`).
        on_scored: Called with the number of frames just scored (progress).

    Returns:
        (one `Detections` per scored frame in original-frame pixels, frames run through backbone + neck).

    Raises:
        ConfigError: Tiles of frames from a shrunk cache (tiles need the frames' own pixels).
    """
    settings = settings or eval_settings()
    if not frames:
        return [], 0
    first_index = clip_indices(frames[0], detector.cfg.num_frames, 1)[0]
    first = _read(video, first_index)
    scale = choose_tile_scale(settings.tile_scale, detector.setup, first)
    grid = None if scale is None else plan_tiles(video.frame_size, scale, _tile_side(settings, video))
    if grid is not None and grid.tiled and tuple(video.reader.stored_size) != tuple(video.frame_size):
        h, w = video.reader.stored_size
        raise ConfigError(f"video {video.name!r}: tiles at scale {scale:g} need its frames' own pixels, but they are "
                          f"read from a cache shrunk to {w}x{h}; score without --cache-max-side")
    kept = {first_index: first}

    def read(index: int) -> np.ndarray:
        return kept.pop(index) if index in kept else _read(video, index)

    runner = ClipRunner(detector.model, settings, detector.verifier)
    return score_video(runner, read, tuple(video.frame_size), frames, detector.cfg.num_frames, grid, on_scored)


def _tile_side(settings: InferenceSettings, video: Video) -> int:
    """The side of a tile, the input size (ConfigError without one: weights that run each frame at its own size)."""
    if settings.img_size is None:
        raise ConfigError(f"video {video.name!r}: tiles need an input size; these weights run each frame at its "
                          f"own size (give --img)")
    return settings.img_size


def _frame_pair(video: Video, frame: int, det: Detections) -> tuple[FrameTruth, FramePredictions]:
    boxes, classes = video.boxes(frame)
    return (FrameTruth(video.name, frame, boxes, classes),
            FramePredictions(video.name, frame, det.boxes_xyxy, det.scores, det.classes))


def evaluate_videos(detector: Detector, videos: Sequence[Video], every: int = 1,
                    settings: InferenceSettings | None = None, progress: bool = True) -> EvalResult:
    """Run the detector over every video and pair its detections with the ground truth.

    Args:
        detector: The model and its device.
        videos: The split's videos.
        every: Score every `every`-th frame of interest (`frame % every == 0`); earlier frames
            still serve as clip context.
        settings: Input size, thresholds and batch size (default `eval_settings()`).
        progress: Show a progress bar of scored frames and videos done.

    Returns:
        The `EvalResult`.
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    plan = [(video, scored_frames(video, every)) for video in videos]
    skipped = sum(len(eval_frames(v, every)) - len(frames) for v, frames in plan)
    truths: list[FrameTruth] = []
    predictions: list[FramePredictions] = []
    processed = 0
    bar = tqdm(total=sum(len(frames) for _, frames in plan), unit="frame", disable=not progress)
    begin = time.perf_counter()
    with bar:
        for n, (video, frames) in enumerate(plan, 1):
            bar.set_description(f"video {n}/{len(plan)} {video.name}")
            detections, count = detect_video(detector, video, frames, settings, bar.update)
            video.reader.release()
            processed += count
            for frame, det in zip(frames, detections, strict=True):
                truth, pred = _frame_pair(video, frame, det)
                truths.append(truth)
                predictions.append(pred)
    seconds = time.perf_counter() - begin
    fps = {v.name: float(v.fps) for v in videos if v.fps and v.fps > 0}
    return EvalResult(truths, predictions, fps, seconds, processed, skipped)
