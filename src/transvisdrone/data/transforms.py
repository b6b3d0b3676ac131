"""Temporally consistent augmentation (paper Sec. III-A): one parameter draw per clip, applied to
every frame, so the motion between frames survives augmentation. With `consistent=False` every
frame gets its own draw (the ablation of the paper's Table VI).

Per frame, in order: random perspective/affine warp onto the output square, HSV gains, gamma,
polarity inversion (grey frames only), box blur, horizontal flip, cutout. Boxes follow the pixels,
are clipped to the output, and a box that becomes degenerate in a frame is dropped in that frame only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .clips import Clip
from .config import AugmentConfig
from .letterbox import Letterbox, apply_letterbox


@dataclass(frozen=True)
class FrameParams:
    """One draw of augmentation parameters for a frame.

    Attributes:
        warp: Array[3, 3] homography from canvas pixels to output pixels.
        hsv_gains: Multipliers of hue, saturation and value.
        blur_kernel: Box-blur kernel side in px; 0 = no blur.
        flip: Mirror left-right.
        cutouts: Rectangles (x1, y1, x2, y2, grey level) painted over the output, px.
        gamma: Exponent of the intensity curve v -> 255 (v / 255) ** gamma; 1 = unchanged.
        invert: Invert the intensities if the frame is grey (a thermal camera's other polarity).
    """

    warp: np.ndarray
    hsv_gains: tuple[float, float, float]
    blur_kernel: int
    flip: bool
    cutouts: tuple[tuple[int, int, int, int, int], ...]
    gamma: float = 1.0
    invert: bool = False


def warp_matrix(
    cfg: AugmentConfig, rng: np.random.Generator, canvas: tuple[int, int], size: int
) -> np.ndarray:
    """YOLOv5's random perspective: centre, perspective, rotate+scale, shear, then place the canvas
    centre at the output centre (shifted by up to `translate` * size).

    Args:
        cfg: Strengths.
        rng: Source of the draw.
        canvas: (height, width) of the image being warped, px.
        size: Side of the square output, px.
    """
    centre = np.eye(3)
    centre[0, 2], centre[1, 2] = -canvas[1] / 2, -canvas[0] / 2
    persp = np.eye(3)
    persp[2, 0], persp[2, 1] = rng.uniform(-cfg.perspective, cfg.perspective, 2)
    rot = np.eye(3)
    angle, scale = rng.uniform(-cfg.degrees, cfg.degrees), rng.uniform(1 - cfg.scale, 1 + cfg.scale)
    rot[:2] = cv2.getRotationMatrix2D((0, 0), angle, scale)
    shear = np.eye(3)
    shear[0, 1], shear[1, 0] = (math.tan(math.radians(a)) for a in rng.uniform(-cfg.shear, cfg.shear, 2))
    move = np.eye(3)
    move[0, 2], move[1, 2] = rng.uniform(0.5 - cfg.translate, 0.5 + cfg.translate, 2) * size
    return move @ shear @ rot @ persp @ centre


def draw_frame_params(
    cfg: AugmentConfig, rng: np.random.Generator, canvas: tuple[int, int], size: int
) -> FrameParams:
    """Draw every augmentation parameter once (for a clip, or for one frame when inconsistent)."""
    warp = warp_matrix(cfg, rng, canvas, size)
    gains = tuple(float(g) for g in rng.uniform(-1, 1, 3) * (cfg.hsv_h, cfg.hsv_s, cfg.hsv_v) + 1)
    blur = int(rng.choice(np.arange(3, cfg.blur_kernel + 1, 2))) if rng.random() < cfg.blur else 0
    flip = bool(rng.random() < cfg.flip_lr)
    cutouts: list[tuple[int, int, int, int, int]] = []
    if rng.random() < cfg.cutout:
        for _ in range(int(rng.integers(1, cfg.cutout_max_boxes + 1))):
            w, h = (int(size * rng.uniform(0.03, 0.25)) for _ in range(2))
            x, y = int(rng.integers(0, size - w + 1)), int(rng.integers(0, size - h + 1))
            cutouts.append((x, y, x + w, y + h, int(rng.integers(64, 192))))
    # drawn only when enabled, so that recipes without them keep their random sequence
    gamma = float(2.0 ** rng.uniform(-cfg.gamma, cfg.gamma)) if cfg.gamma else 1.0
    invert = bool(rng.random() < cfg.invert) if cfg.invert else False
    return FrameParams(warp, gains, blur, flip, tuple(cutouts), gamma, invert)


def warp_boxes(boxes: np.ndarray, matrix: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Warp Array[n, 4] xyxy boxes by a homography onto a `size` square output.

    Returns:
        (Array[m, 4] float32 boxes clipped to the output, Array[n] bool: which input boxes were kept).
        A box is kept if it is over 1 px wide and high after clipping, keeps at least 10 % of its
        warped area inside the output and is not stretched beyond aspect ratio 20.
    """
    if not len(boxes):
        return boxes.reshape(0, 4).astype(np.float32), np.zeros(0, bool)
    corners = boxes[:, [0, 1, 2, 1, 2, 3, 0, 3]].reshape(-1, 2)  # n*4 corners, x y
    xyw = np.concatenate([corners, np.ones((len(corners), 1))], axis=1) @ matrix.T
    xy = (xyw[:, :2] / xyw[:, 2:3]).reshape(-1, 4, 2)
    warped = np.concatenate([xy.min(axis=1), xy.max(axis=1)], axis=1)
    clipped = warped.clip(0, size)
    w, h = clipped[:, 2] - clipped[:, 0], clipped[:, 3] - clipped[:, 1]
    area = (warped[:, 2] - warped[:, 0]) * (warped[:, 3] - warped[:, 1])
    keep = (w > 1) & (h > 1) & (w * h >= 0.1 * area) & (np.maximum(w / (h + 1e-9), h / (w + 1e-9)) < 20)
    return clipped[keep].astype(np.float32), keep


def _hsv(image: np.ndarray, gains: tuple[float, float, float]) -> np.ndarray:
    if gains == (1.0, 1.0, 1.0):
        return image
    hue, sat, val = cv2.split(cv2.cvtColor(image, cv2.COLOR_BGR2HSV))
    x = np.arange(256, dtype=np.float32)
    lut_h = ((x * gains[0]) % 180).astype(np.uint8)
    lut_s = (x * gains[1]).clip(0, 255).astype(np.uint8)
    lut_v = (x * gains[2]).clip(0, 255).astype(np.uint8)
    merged = cv2.merge((cv2.LUT(hue, lut_h), cv2.LUT(sat, lut_s), cv2.LUT(val, lut_v)))
    return cv2.cvtColor(merged, cv2.COLOR_HSV2BGR)


def _sensor_tone(image: np.ndarray, gamma: float, invert: bool) -> np.ndarray:
    """Another sensor's intensity curve: Array[H, W, 3] uint8 through v -> 255 (v / 255) ** gamma, then
    inverted when `invert` and the frame is grey (all channels equal)."""
    if gamma != 1.0:
        lut = (255.0 * (np.arange(256) / 255.0) ** gamma).round().clip(0, 255).astype(np.uint8)
        image = cv2.LUT(image, lut)
    if invert and np.array_equal(image[..., 0], image[..., 1]) and np.array_equal(image[..., 0], image[..., 2]):
        image = 255 - image
    return image


def _cut(boxes: np.ndarray, cutouts: tuple[tuple[int, int, int, int, int], ...]) -> np.ndarray:
    """Which boxes stay visible: at most 60 % of a box may be covered by any one cutout."""
    keep = np.ones(len(boxes), bool)
    for x1, y1, x2, y2, _ in cutouts:
        iw = (np.minimum(boxes[:, 2], x2) - np.maximum(boxes[:, 0], x1)).clip(0)
        ih = (np.minimum(boxes[:, 3], y2) - np.maximum(boxes[:, 1], y1)).clip(0)
        area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
        keep &= iw * ih <= 0.6 * area
    return keep


def apply_frame_params(
    image: np.ndarray,
    boxes: np.ndarray,
    classes: np.ndarray,
    params: FrameParams,
    size: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Augment one frame: Array[H, W, 3] uint8 canvas -> Array[size, size, 3] uint8, boxes in step."""
    if image.shape[:2] == (size, size) and np.array_equal(params.warp, np.eye(3)):  # no geometry drawn
        kept_boxes, kept = boxes.astype(np.float32), np.ones(len(boxes), bool)
    else:
        if params.warp[2, 0] or params.warp[2, 1]:
            image = cv2.warpPerspective(image, params.warp, (size, size), borderValue=(114, 114, 114))
        else:
            image = cv2.warpAffine(image, params.warp[:2], (size, size), borderValue=(114, 114, 114))
        kept_boxes, kept = warp_boxes(boxes, params.warp, size)
    boxes, classes = kept_boxes, classes[kept]
    image = _hsv(image, params.hsv_gains)
    image = _sensor_tone(image, params.gamma, params.invert)
    if params.blur_kernel:
        image = cv2.blur(image, (params.blur_kernel, params.blur_kernel))
    if params.flip:
        image = cv2.flip(image, 1)
        boxes = np.stack([size - boxes[:, 2], boxes[:, 1], size - boxes[:, 0], boxes[:, 3]], axis=1)
    if params.cutouts:
        image = image.copy()
        for x1, y1, x2, y2, grey in params.cutouts:
            image[y1:y2, x1:x2] = grey
        keep = _cut(boxes, params.cutouts)
        boxes, classes = boxes[keep], classes[keep]
    return image, boxes.astype(np.float32).reshape(-1, 4), classes


def augment_clip(
    clip: Clip, cfg: AugmentConfig, size: int, rng: np.random.Generator
) -> tuple[Clip, list[FrameParams]]:
    """Augment a clip onto `size` x `size` frames: one draw for all frames if `cfg.consistent`,
    one per frame otherwise.

    Args:
        clip: Frames on a common canvas (letterboxed, or a 2s x 2s mosaic).
        cfg: Strengths and the consistency switch.
        size: Output side, px.
        rng: Source of the draw(s).

    Returns:
        The augmented clip and the parameters used for each frame.
    """
    canvas = clip.frames[0].shape[:2]
    first = draw_frame_params(cfg, rng, canvas, size)
    params = (
        [first] * len(clip.frames)
        if cfg.consistent
        else [first] + [draw_frame_params(cfg, rng, canvas, size) for _ in clip.frames[1:]]
    )
    out = Clip([], [], [])
    for frame, boxes, classes, p in zip(clip.frames, clip.boxes, clip.classes, params, strict=True):
        image, b, c = apply_frame_params(frame, boxes, classes, p, size)
        out.frames.append(image)
        out.boxes.append(b)
        out.classes.append(c)
    return out, params


def letterbox_clip(clip: Clip, box: Letterbox) -> Clip:
    """Letterbox every frame of a clip (original pixels -> input pixels), boxes in step."""
    return Clip(
        [apply_letterbox(f, box) for f in clip.frames],
        [box.to_input(b).astype(np.float32) for b in clip.boxes],
        list(clip.classes),
    )
