"""Drawing pieces of the synthetic videos: sprite masks, motion blur, blending, erratic motion."""

from __future__ import annotations

import math

import cv2
import numpy as np


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cell: int) -> np.ndarray:
    """Array[shape] float32 in about [-1, 1]: random values on a coarse grid, resized smoothly."""
    coarse = rng.uniform(-1, 1, (max(2, shape[0] // cell), max(2, shape[1] // cell))).astype(np.float32)
    return cv2.resize(coarse, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def speck(size: float) -> np.ndarray:
    """Soft round mask, Array[k, k] float32 in [0, 1] (the `temporal` drones and their decoys)."""
    k = int(math.ceil(size)) + 2
    yy, xx = np.mgrid[:k, :k] - (k - 1) / 2
    return np.clip(1.2 - np.hypot(xx, yy) / (size / 2), 0, 1).astype(np.float32)


def quadcopter(size: float, angle: float) -> np.ndarray:
    """Antialiased quadcopter silhouette (body, two arms, four rotors), Array[k, k] float32 in [0, 1]."""
    ss, k = 4, int(math.ceil(size)) + 2
    canvas = np.zeros((k * ss, k * ss), np.uint8)
    c, r = k * ss / 2, size * ss / 2
    thick = max(1, int(size * ss / 10))
    for a in (angle + math.pi / 4, angle + 3 * math.pi / 4):
        dx, dy = r * 0.7 * math.cos(a), r * 0.7 * math.sin(a)
        cv2.line(canvas, (int(c - dx), int(c - dy)), (int(c + dx), int(c + dy)), 255, thick, cv2.LINE_AA)
        for s in (-1, 1):
            cv2.circle(canvas, (int(c + s * dx), int(c + s * dy)), max(1, int(r * 0.3)), 255, -1, cv2.LINE_AA)
    cv2.circle(canvas, (int(c), int(c)), max(1, int(r * 0.25)), 255, -1, cv2.LINE_AA)
    return cv2.resize(canvas, (k, k), interpolation=cv2.INTER_AREA).astype(np.float32) / 255


def bird(size: float, phase: float) -> np.ndarray:
    """Flapping V shape, Array[k, k] float32 in [0, 1]."""
    ss, k = 4, int(math.ceil(size)) + 2
    canvas = np.zeros((k * ss, k * ss), np.uint8)
    c, r = k * ss / 2, size * ss / 2
    lift = r * 0.6 * math.sin(phase)
    for s in (-1, 1):
        cv2.line(
            canvas, (int(c), int(c)), (int(c + s * r), int(c - lift)), 255, max(1, int(r / 4)), cv2.LINE_AA
        )
    return cv2.resize(canvas, (k, k), interpolation=cv2.INTER_AREA).astype(np.float32) / 255


def motion_blur(mask: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Smear a mask along `velocity` (px/frame): a line kernel as long as the displacement."""
    length = int(round(float(np.hypot(*velocity))))
    if length < 2:
        return mask
    k = length | 1
    kernel = np.zeros((k, k), np.float32)
    d = velocity / np.hypot(*velocity) * (k - 1) / 2
    cv2.line(
        kernel, (int(k // 2 - d[0]), int(k // 2 - d[1])), (int(k // 2 + d[0]), int(k // 2 + d[1])), 1.0, 1
    )
    padded = cv2.copyMakeBorder(mask, k, k, k, k, cv2.BORDER_CONSTANT, value=0)
    return cv2.filter2D(padded, -1, kernel / kernel.sum())


def paste(image: np.ndarray, mask: np.ndarray, centre: np.ndarray, delta: float) -> np.ndarray | None:
    """Blend `mask` at `centre` into float image, shifting the local brightness by `delta`.

    Returns the xyxy box of the mask's visible pixels (over a quarter of its peak), or None if none is.
    """
    h, w = image.shape[:2]
    k0, k1 = mask.shape
    x0, y0 = int(round(centre[0] - k1 / 2)), int(round(centre[1] - k0 / 2))
    xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x0 + k1, w), min(y0 + k0, h)
    if xa >= xb or ya >= yb:
        return None
    m = mask[ya - y0 : yb - y0, xa - x0 : xb - x0, None]
    patch = image[ya:yb, xa:xb]
    patch += m * (np.clip(patch.mean(axis=(0, 1)) + delta, 0, 255) - patch)
    # Relative threshold: a long motion smear lowers the peak of a tiny drone's mask.
    ys, xs = np.nonzero(m[..., 0] > 0.25 * mask.max())
    if not len(xs):
        return None
    return np.array([xa + xs.min(), ya + ys.min(), xa + xs.max() + 1, ya + ys.max() + 1], np.float32)


def random_walk(
    rng: np.random.Generator,
    frames: int,
    start: np.ndarray,
    speed: float,
    turn: float,
    bounds: tuple[float, float, float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """Erratic 2-D motion: velocity with random kicks and sudden turns, bouncing inside `bounds`
    (x0, y0, x1, y1). Returns positions and velocities, each Array[frames, 2]."""
    pos, vel = np.zeros((frames, 2)), np.zeros((frames, 2))
    p, v = start.astype(np.float64), rng.normal(0, speed, 2)
    for t in range(frames):
        v = 0.9 * v + rng.normal(0, speed * 0.3, 2)
        if rng.random() < turn:
            v = rng.normal(0, speed * 1.5, 2)
        p = p + v
        for axis, (lo, hi) in enumerate(((bounds[0], bounds[2]), (bounds[1], bounds[3]))):
            if not lo <= p[axis] <= hi:
                v[axis] = -v[axis]
                p[axis] = np.clip(p[axis], lo, hi)
        pos[t], vel[t] = p, v
    return pos, vel
