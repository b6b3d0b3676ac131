"""Clips: which frames form the clip of a frame of interest, and which frames are sampled.

A clip is causal: the clip for frame `f` at stride `s` is frames f-(T-1)s, ..., f-s, f, the frame
of interest last. At the start of a video, where fewer than T-1 earlier frames exist, indices below
0 are clamped to 0, i.e. the first frame is repeated (`clip_indices(2, 5, 1) == [0, 0, 0, 1, 2]`).
Training, evaluation and streaming inference (which fills its ring buffer with the first frame)
all share this rule, so a detector sees the same input for frame `f` whichever path it runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .video import Video


def clip_indices(frame: int, num_frames: int, stride: int = 1) -> list[int]:
    """Frame indices of the causal clip ending at `frame`.

    Args:
        frame: The frame of interest (0-based), last in the clip.
        num_frames: Clip length T >= 1.
        stride: Step between clip frames, >= 1.

    Returns:
        T indices, non-decreasing, the last equal to `frame`; indices before the first frame are 0.
    """
    if frame < 0 or num_frames < 1 or stride < 1:
        raise ValueError(
            f"need frame >= 0, num_frames >= 1, stride >= 1; got {frame}, {num_frames}, {stride}"
        )
    return [max(0, frame - (num_frames - 1 - k) * stride) for k in range(num_frames)]


@dataclass
class Clip:
    """T frames with their boxes, in whatever pixel space the current step works in.

    Attributes:
        frames: T arrays [H, W, 3] uint8 BGR.
        boxes: T arrays [n_t, 4] float32 xyxy pixels.
        classes: T arrays [n_t] int64.
    """

    frames: list[np.ndarray]
    boxes: list[np.ndarray]
    classes: list[np.ndarray]


def read_clip(video: Video, indices: list[int]) -> Clip:
    """Frames and boxes of `indices` from `video`, reading a repeated index only once. Boxes are in
    the pixels of the frames as read (scaled down from the labels' pixels for a shrunk cache)."""
    frames = {i: video.frame(i) for i in dict.fromkeys(indices)}
    labels = [video.boxes(i) for i in indices]
    boxes = [b for b, _ in labels]
    stored_w, source_w = frames[indices[0]].shape[1], video.frame_size[1]
    if stored_w != source_w:
        boxes = [(b * (stored_w / source_w)).astype(np.float32) for b in boxes]
    return Clip([frames[i] for i in indices], boxes, [c for _, c in labels])


@dataclass(frozen=True)
class FramePools:
    """Candidate frames of interest of a split, as Array[n, 2] int64 rows (video index, frame).

    Attributes:
        positive: Labelled frames with at least one box.
        negative: Labelled frames known to hold no target.
        unlabelled: Frames without annotation.
        hard_negative: Negative frames to draw more often (a subset of `negative`; see
            `hard_negatives.py`), empty if none.
    """

    positive: np.ndarray
    negative: np.ndarray
    unlabelled: np.ndarray
    hard_negative: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))


def _rows(video_index: int, frames: np.ndarray) -> np.ndarray:
    return np.stack([np.full(len(frames), video_index), frames], axis=1).astype(np.int64)


def frame_pools(videos: list[Video]) -> FramePools:
    """Sort every frame of interest of `videos` into positive, negative and unlabelled."""
    pools: dict[str, list[np.ndarray]] = {"positive": [], "negative": [], "unlabelled": []}
    for v, video in enumerate(videos):
        frames = np.arange(video.frames_of_interest().start, video.frames_of_interest().stop)
        entries = {f: len(b) for f, b in video.labels.boxes.items()}
        has_entry = np.array([f in entries for f in frames], bool)
        has_box = np.array([entries.get(f, 0) > 0 for f in frames], bool)
        known = has_entry | video.labels.rest_labelled
        pools["positive"].append(_rows(v, frames[has_box]))
        pools["negative"].append(_rows(v, frames[known & ~has_box]))
        pools["unlabelled"].append(_rows(v, frames[~known]))
    return FramePools(**{k: np.concatenate(r) if r else np.zeros((0, 2), np.int64) for k, r in pools.items()})


def _draw(pool: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` rows of `pool`, without replacement while the pool is large enough."""
    return pool[rng.choice(len(pool), size=count, replace=count > len(pool))]


def draw_train_frames(
    pools: FramePools, negative_fraction: float, unlabelled_fraction: float, rng: np.random.Generator,
    hard_negative_share: float = 0.0,
) -> np.ndarray:
    """One epoch of training frames of interest: every positive frame, plus background frames so
    that about `negative_fraction` and `unlabelled_fraction` of the epoch come from those pools
    (drawn without replacement while a pool is large enough), `hard_negative_share` of the
    negative ones from `pools.hard_negative` when it is not empty.

    Returns:
        Array[n, 2] int64 rows (video index, frame), in pool order (shuffle in the loader).
    """
    positive_share = 1.0 - negative_fraction - unlabelled_fraction
    parts = [pools.positive]
    for pool, share in ((pools.negative, negative_fraction), (pools.unlabelled, unlabelled_fraction)):
        count = int(round(len(pools.positive) * share / positive_share)) if len(pool) else 0
        hard = int(round(count * hard_negative_share)) if pool is pools.negative and len(pools.hard_negative) else 0
        if hard:
            parts.append(_draw(pools.hard_negative, hard, rng))
        if count - hard:
            parts.append(_draw(pool, count - hard, rng))
    return np.concatenate(parts)


def eval_frames(video: Video, every: int = 1) -> list[int]:
    """Frames of interest walked at evaluation: those of the video's span with `frame % every == 0`
    (the Dogfight protocol scores every 4th frame)."""
    return [f for f in video.frames_of_interest() if f % every == 0]
