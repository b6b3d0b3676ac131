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
from ..data.letterbox import letterbox_params
from ..data.video import Video
from ..errors import DataError
from ..inference.clip_runner import ClipRunner, InferenceSettings
from ..inference.postprocess import Detections
from ..inference.verify import at_source_size
from ..metrics.frames import FramePredictions, FrameTruth

__all__ = ["EvalResult", "detect_video", "eval_settings", "evaluate_videos", "scored_frames"]


def eval_settings(**overrides: object) -> InferenceSettings:
    """The settings of an evaluation: `InferenceSettings` with a score threshold of 0.001 and NMS IoU
    0.6 (YOLOv5's val: the precision-recall curve reaches high recall), updated by `overrides`."""
    return InferenceSettings(**{"conf": 0.001, "iou": 0.6, **overrides})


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
    """Detections of `frames` of one video, each on its causal clip, with cached per-frame features.

    Args:
        detector: The model (eval mode), its device and optional verifier.
        video: The video; frames are read in increasing order, each at most once.
        frames: Scored frames, increasing.
        settings: Input size, thresholds and batch size (default `eval_settings()`).
        on_scored: Called with the number of frames just scored (progress).

    Returns:
        (one `Detections` per scored frame in original-frame pixels, frames run through backbone + neck).
    """
    settings = settings or eval_settings()
    if settings.tile_scale is not None:
        return _detect_video_tiled(detector, video, frames, settings, on_scored)
    runner = ClipRunner(detector.model, settings, detector.verifier)
    clips = [clip_indices(f, detector.cfg.num_frames, 1) for f in frames]
    needed = sorted({i for clip in clips for i in clip})
    box = letterbox_params(video.frame_size, settings.img_size, max(detector.cfg.strides), square=False)
    store: dict[int, list[torch.Tensor]] = {}  # frame -> per level Tensor[V, C, H, W]
    images: dict[int, np.ndarray] = {}
    results: list[Detections] = []
    ready = 0  # clips[:ready] have every frame's features
    for start in range(0, len(needed), settings.batch_size):
        chunk = needed[start:start + settings.batch_size]
        read = {i: _read(video, i) for i in chunk}
        if detector.verifier is not None:
            images.update({i: at_source_size(frame, video.frame_size) for i, frame in read.items()})
        feats = runner.extract([read[i] for i in chunk], box)  # per level [V, N, C, H, W]
        for n, i in enumerate(chunk):
            store[i] = [level[:, n] for level in feats]
        while ready < len(clips) and clips[ready][-1] <= chunk[-1]:
            ready += 1
        final = start + settings.batch_size >= len(needed)
        while ready - len(results) >= settings.batch_size or (final and ready > len(results)):
            batch = clips[len(results):min(ready, len(results) + settings.batch_size)]
            levels = [torch.stack([torch.stack([store[i][level] for i in clip], dim=1) for clip in batch], dim=1)
                      for level in range(len(feats))]  # per level [V, B, T, C, H, W]
            clip_images = [[images[i] for i in clip] for clip in batch] if detector.verifier is not None else None
            results += runner.detect(levels, [box] * len(batch), clip_images)
            if on_scored is not None:
                on_scored(len(batch))
        if len(results) < len(clips):  # drop features no pending clip needs
            for i in [i for i in store if i < clips[len(results)][0]]:
                del store[i]
                images.pop(i, None)
    return results, len(needed)


def _detect_video_tiled(detector: Detector, video: Video, frames: Sequence[int], settings: InferenceSettings,
                        on_scored: Callable[[int], None] | None) -> tuple[list[Detections], int]:
    """`detect_video` with tiles (`settings.tile_scale`): every frame up to the last scored one streams
    through `stream.tiled.TiledStreamingDetector`, which equals tiled clip scoring (tested)."""
    engine, _ = detector.stream_engine(settings.img_size, settings.conf, settings.iou, settings.max_detections,
                                       classes=settings.classes, augment=settings.augment,
                                       tile_scale=settings.tile_scale)
    wanted, results = set(frames), []
    last = max(frames, default=-1)
    for index in range(last + 1):
        detections = engine(_read(video, index))
        if index in wanted:
            results.append(detections)
            if on_scored is not None:
                on_scored(1)
    return results, last + 1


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
