"""Native-scale training windows: a crop of at most img_size x img_size pixels cut from every frame of
a clip at the scale the frames were read at, instead of the whole frame shrunk to fit the input.

Letterboxing a 640x512 frame into a 320 px input halves every object, and a drone of a few pixels
loses what little it has. With `DataConfig.native_windows` training keeps each frame's own scale
and shows the detector a window of it (the same window on every frame of the clip, so motion is
kept), placed at random among the windows that hold all of the frame of interest's boxes; a frame
no larger than the input is used whole. Inference then runs each video at its own resolution
(`eval_settings(img_size=None)`), so objects are as large as in training.
"""

from __future__ import annotations

import numpy as np

from .clips import Clip


def _offset(lo: float, hi: float, extent: int, window: int, rng: np.random.Generator) -> int:
    """Start of a `window`-long span inside [0, extent) covering [lo, hi] if one exists, uniform among
    those (or among all spans when none covers it or `lo > hi`, i.e. there is no box)."""
    free = extent - window
    if free <= 0:
        return 0
    first, last = max(0, int(np.ceil(hi)) - window), min(free, int(np.floor(lo)))
    if lo > hi or first > last:
        first, last = 0, free
    return int(rng.integers(first, last + 1))


def draw_window(frame_size: tuple[int, int], boxes: np.ndarray, size: int,
                rng: np.random.Generator) -> tuple[int, int, int, int]:
    """A window (x1, y1, x2, y2) of at most `size` x `size` pixels in a frame of `frame_size` (h, w).

    Args:
        frame_size: (height, width) of the frames as read.
        boxes: Array[n, 4] float xyxy boxes of the frame of interest (n may be 0), which the window
            holds whole where it can.
        size: The network input side.
        rng: Source of the position.
    """
    h, w = frame_size
    win_w, win_h = min(w, size), min(h, size)
    if len(boxes):
        (x1, y1), (x2, y2) = boxes[:, :2].min(0), boxes[:, 2:].max(0)
    else:
        x1 = y1 = 1.0
        x2 = y2 = 0.0  # lo > hi: no box to hold
    x0 = _offset(x1, x2, w, win_w, rng)
    y0 = _offset(y1, y2, h, win_h, rng)
    return x0, y0, x0 + win_w, y0 + win_h


def window_clip(clip: Clip, window: tuple[int, int, int, int]) -> Clip:
    """Cut `window` (x1, y1, x2, y2) out of every frame of `clip`; boxes are shifted into it, clipped
    to it, and dropped where less than 2 px of them remain on either axis (as in the mosaic)."""
    x1, y1, x2, y2 = window
    frames = [np.ascontiguousarray(f[y1:y2, x1:x2]) for f in clip.frames]
    boxes, classes = [], []
    for b, c in zip(clip.boxes, clip.classes, strict=True):
        moved = (b - np.array([x1, y1, x1, y1], np.float32)).astype(np.float32)
        moved[:, [0, 2]] = moved[:, [0, 2]].clip(0, x2 - x1)
        moved[:, [1, 3]] = moved[:, [1, 3]].clip(0, y2 - y1)
        keep = (moved[:, 2] - moved[:, 0] > 1) & (moved[:, 3] - moved[:, 1] > 1)
        boxes.append(moved[keep])
        classes.append(c[keep])
    return Clip(frames, boxes, classes)


def native_window(clip: Clip, size: int, rng: np.random.Generator) -> Clip:
    """`clip` cut to a window drawn by `draw_window` around its last frame's (the frame of interest's)
    boxes."""
    return window_clip(clip, draw_window(clip.frames[-1].shape[:2], clip.boxes[-1], size, rng))
