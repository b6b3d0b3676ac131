"""Mosaic of four clips (YOLOv5's mosaic, per clip): every frame t of the output is the 2x2 mosaic
of frame t of each clip around one centre, so objects keep their motion inside their tile."""

from __future__ import annotations

import cv2
import numpy as np

from .clips import Clip


def draw_centre(size: int, rng: np.random.Generator) -> tuple[int, int]:
    """Mosaic centre (x, y) on the 2*size canvas, uniform in [size/2, 3*size/2)."""
    return int(rng.uniform(size / 2, 3 * size / 2)), int(rng.uniform(size / 2, 3 * size / 2))


def _tile_regions(k: int, centre: tuple[int, int], w: int, h: int, size: int) -> tuple[tuple[int, ...], ...]:
    """(canvas region, source region) as (x1, y1, x2, y2) of tile k = 0 top-left, 1 top-right,
    2 bottom-left, 3 bottom-right, for a w x h image meeting the centre with one corner."""
    xc, yc = centre
    s2 = 2 * size
    if k == 0:
        a = (max(xc - w, 0), max(yc - h, 0), xc, yc)
        b = (w - (a[2] - a[0]), h - (a[3] - a[1]), w, h)
    elif k == 1:
        a = (xc, max(yc - h, 0), min(xc + w, s2), yc)
        b = (0, h - (a[3] - a[1]), a[2] - a[0], h)
    elif k == 2:
        a = (max(xc - w, 0), yc, xc, min(s2, yc + h))
        b = (w - (a[2] - a[0]), 0, w, a[3] - a[1])
    else:
        a = (xc, yc, min(xc + w, s2), min(s2, yc + h))
        b = (0, 0, a[2] - a[0], a[3] - a[1])
    return a, b


def mosaic_frame(
    frames: list[np.ndarray],
    boxes: list[np.ndarray],
    classes: list[np.ndarray],
    centre: tuple[int, int],
    size: int,
    scaleup: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One 2x2 mosaic frame.

    Args:
        frames: Four Array[H_k, W_k, 3] uint8 frames; each is resized to `size` on its longer side
            (without `scaleup`, only a frame larger than that is).
        boxes: Four Array[n_k, 4] float32 xyxy boxes in their frame's pixels.
        classes: Four Array[n_k] int64.
        centre: Where the four tiles meet, (x, y) on the canvas.
        size: Output side s; the canvas is 2s x 2s.

    Returns:
        (Array[2s, 2s, 3] uint8 canvas, Array[n, 4] float32 boxes clipped to their tile, Array[n]).
    """
    canvas = np.full((2 * size, 2 * size, 3), 114, np.uint8)
    out_boxes, out_classes = [], []
    for k, (frame, b, c) in enumerate(zip(frames, boxes, classes, strict=True)):
        r = size / max(frame.shape[:2])
        if not scaleup:
            r = min(r, 1.0)
        h, w = round(frame.shape[0] * r), round(frame.shape[1] * r)
        if (h, w) != frame.shape[:2]:
            frame = cv2.resize(frame, (w, h), interpolation=cv2.INTER_LINEAR)
        (xa1, ya1, xa2, ya2), (xb1, yb1, xb2, yb2) = _tile_regions(k, centre, w, h, size)
        canvas[ya1:ya2, xa1:xa2] = frame[yb1:yb2, xb1:xb2]
        moved = b * r + np.array([xa1 - xb1, ya1 - yb1] * 2, np.float32)
        # Clip to the tile, not the canvas: a box cut by the tile edge must not reach into a neighbour.
        moved[:, [0, 2]] = moved[:, [0, 2]].clip(xa1, xa2)
        moved[:, [1, 3]] = moved[:, [1, 3]].clip(ya1, ya2)
        keep = (moved[:, 2] - moved[:, 0] > 1) & (moved[:, 3] - moved[:, 1] > 1)
        out_boxes.append(moved[keep])
        out_classes.append(c[keep])
    return canvas, np.concatenate(out_boxes).astype(np.float32), np.concatenate(out_classes)


def mosaic_clip(clips: list[Clip], centres: list[tuple[int, int]], size: int, scaleup: bool = True) -> Clip:
    """Mosaic of four clips of equal length, frame by frame, with one centre per frame (the same
    centre on every frame for temporally consistent augmentation); `scaleup` as in `mosaic_frame`."""
    frames, boxes, classes = [], [], []
    for t, centre in enumerate(centres):
        canvas, b, c = mosaic_frame(
            [clip.frames[t] for clip in clips],
            [clip.boxes[t] for clip in clips],
            [clip.classes[t] for clip in clips],
            centre,
            size,
            scaleup,
        )
        frames.append(canvas)
        boxes.append(b)
        classes.append(c)
    return Clip(frames, boxes, classes)
