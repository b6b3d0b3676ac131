"""A camera shift: frames as another camera would show them, for scoring a detector off its own camera.

`shift_frame` upscales a frame (bilinear, so targets grow with it), changes its tone (for grey, i.e.
thermal, sources sometimes the polarity; gamma, contrast, brightness), adds mild sensor noise and burns in
a sensor overlay: changing telemetry text in the corners, white in a dark outline, and an open crosshair
at the centre, drawn where a sensor draws them whatever lies beneath. `scale_boxes` moves boxes with the
pixels. A video's settings (`ShiftParams`) are drawn from a seed and its name alone.
`tools/make_camera_shift.py` writes a shifted copy of a split with them.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
WHITE, DARK = (255, 255, 255), (16, 16, 16)  # grey colours keep grey frames grey
Rect = tuple[int, int, int, int]  # x1, y1, x2, y2 pixels, right and bottom exclusive


@dataclass(frozen=True)
class ShiftParams:
    """One video's camera.

    Attributes:
        scale: Upscaling factor of the frames (and the boxes); the overlay shows it as the zoom.
        grey: The source is grey (thermal): polarity may flip and the overlay says IR.
        invert: Polarity flipped (white-hot <-> black-hot); grey sources only.
        gamma: Exponent of the tone curve, in [0.6, 1.6].
        contrast: Slope of the tone curve about mid-grey, in [0.75, 1.35].
        brightness: Offset of the tone curve, fraction of full scale, in [-0.1, 0.1].
        noise_sigma: Standard deviation of the sensor noise, grey levels (0-255), in [1, 4].
        noise_seed: Seed of the noise; frame k's field is seeded from (noise_seed, k).
        clock_s: Time of day of frame 0, whole seconds (the overlay's time code).
        azimuth_deg, elevation_deg, pan_deg_s, range_m, fov_deg, camera: What the overlay shows.
    """

    scale: int
    grey: bool
    invert: bool
    gamma: float
    contrast: float
    brightness: float
    noise_sigma: float
    noise_seed: int
    clock_s: int
    azimuth_deg: float
    elevation_deg: float
    pan_deg_s: float
    range_m: float
    fov_deg: float
    camera: int


def draw_params(name: str, seed: int, grey: bool, scale: int = 2) -> ShiftParams:
    """The camera of video `name`: a function of `seed` and the name alone (the same draws for grey or not)."""
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    flip = bool(rng.random() < 0.5)
    return ShiftParams(
        scale=scale, grey=grey, invert=grey and flip, gamma=float(rng.uniform(0.6, 1.6)),
        contrast=float(rng.uniform(0.75, 1.35)), brightness=float(rng.uniform(-0.1, 0.1)),
        noise_sigma=float(rng.uniform(1.0, 4.0)), noise_seed=int(rng.integers(2**31)),
        clock_s=int(rng.integers(86400)), azimuth_deg=float(rng.uniform(0, 360)),
        elevation_deg=float(rng.uniform(2, 40)), pan_deg_s=float(rng.uniform(-3, 3)),
        range_m=float(rng.uniform(150, 2500)), fov_deg=float(rng.uniform(3, 12)), camera=int(rng.integers(1, 5)))


def upscale(frame: np.ndarray, factor: int) -> np.ndarray:
    """Array[H, W, C] uint8 -> Array[factor*H, factor*W, C] uint8, bilinear."""
    h, w = frame.shape[:2]
    return cv2.resize(frame, (w * factor, h * factor), interpolation=cv2.INTER_LINEAR)


def scale_boxes(boxes_xyxy: np.ndarray, factor: int, frame_size: tuple[int, int]) -> np.ndarray:
    """Array[n, 4] xyxy source pixels -> Array[n, 4] float64 xyxy pixels of the frame upscaled by
    `factor`, clipped to its (height, width) `frame_size`."""
    out = np.asarray(boxes_xyxy, np.float64).reshape(-1, 4) * factor
    out[:, [0, 2]] = out[:, [0, 2]].clip(0, frame_size[1])
    out[:, [1, 3]] = out[:, [1, 3]].clip(0, frame_size[0])
    return out


def tone_curve(params: ShiftParams) -> np.ndarray:
    """Array[256] uint8 look-up table: polarity, then gamma, then contrast and brightness about mid-grey.
    Rising, or falling when `params.invert` (never both ways)."""
    x = np.arange(256) / 255.0
    x = 1.0 - x if params.invert else x
    y = (x**params.gamma - 0.5) * params.contrast + 0.5 + params.brightness
    return np.round(np.clip(y, 0.0, 1.0) * 255).astype(np.uint8)


def apply_tone(frame: np.ndarray, params: ShiftParams) -> np.ndarray:
    """Array[H, W, C] uint8 through `tone_curve(params)`, the same curve on every channel."""
    return cv2.LUT(frame, tone_curve(params))


def add_noise(frame: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    """Array[H, W, C] uint8 plus one Gaussian field of std `sigma` grey levels on every channel (noise in
    luminance, as a sensor's that survives compression; grey frames stay grey), rounded and saturated.
    The same `seed` gives the same field (drawn by OpenCV's RNG, reseeded here: 4x faster than numpy's)."""
    noise = np.empty(frame.shape[:2], np.float32)
    cv2.setRNGSeed(seed)
    cv2.randn(noise, 0.0, sigma)
    return cv2.add(frame, cv2.merge([noise] * frame.shape[2]), dtype=cv2.CV_8U)


def telemetry(params: ShiftParams, index: int, fps: float) -> dict[str, list[str]]:
    """The overlay's text at frame `index`, by corner (`top_left`, ...; lines top to bottom)."""
    rate = max(1, round(fps))
    t, clock = index / fps, params.clock_s + index // rate
    azimuth = (params.azimuth_deg + params.pan_deg_s * t + 2.0 * math.sin(0.7 * t)) % 360
    elevation = params.elevation_deg + 1.5 * math.sin(0.4 * t)
    range_m = round(params.range_m + 0.1 * params.range_m * math.sin(0.25 * t))
    mode = ("IR BH" if params.invert else "IR WH") if params.grey else "EO"
    return {
        "top_left": [f"{clock // 3600 % 24:02d}:{clock // 60 % 60:02d}:{clock % 60:02d}:{index % rate:02d}",
                     f"CAM{params.camera} {mode}"],
        "top_right": [f"AZ {azimuth:06.2f}", f"EL {elevation:+06.2f}"],
        "bottom_left": [f"ZOOM {params.scale:.1f}X", f"FOV {params.fov_deg / params.scale:05.2f}"],
        "bottom_right": [f"FRM {index:06d}", f"RNG {range_m:05d}M"],
    }


def _font(frame_size: tuple[int, int]) -> tuple[float, int, int]:
    """(font scale, stroke px, outline px) for a frame height: text about 3% of the height."""
    scale = frame_size[0] / 800
    return scale, max(1, round(scale * 1.5)), max(2, round(scale * 2))


def _pad(frame_size: tuple[int, int]) -> int:
    """How far past its nominal box a stroke, its antialiasing and its outline may reach, px."""
    _, stroke, outline = _font(frame_size)
    return stroke + outline + 1


def text_layout(frame_size: tuple[int, int], lines: dict[str, list[str]]) -> list[tuple[str, tuple[int, int], Rect]]:
    """Where each line of `telemetry` goes on a (height, width) frame: (text, baseline origin (x, y) px,
    the rect its outlined glyphs stay within)."""
    h, w = frame_size
    scale, stroke, _ = _font(frame_size)
    margin, pad = round(0.02 * h), _pad(frame_size)
    placed = []
    for corner, texts in lines.items():
        top = corner.startswith("top")
        y = margin
        for text in texts if top else texts[::-1]:
            (tw, th), base = cv2.getTextSize(text, FONT, scale, stroke)
            x = margin if corner.endswith("left") else w - margin - tw
            y1 = y if top else h - y - th - base
            placed.append((text, (x, y1 + th), (x - pad, y1 - pad, x + tw + pad, y1 + th + base + pad)))
            y += th + base + pad
    return placed


def crosshair(frame_size: tuple[int, int]) -> tuple[list[tuple[tuple[int, int], tuple[int, int]]], Rect]:
    """An open crosshair at the centre of a (height, width) frame: four segments (end points px) that
    leave the centre itself clear, and the rect they stay within."""
    h, w = frame_size
    cx, cy, gap, arm = w // 2, h // 2, round(0.03 * h), round(0.09 * h)
    segments = [((cx - arm, cy), (cx - gap, cy)), ((cx + gap, cy), (cx + arm, cy)),
                ((cx, cy - arm), (cx, cy - gap)), ((cx, cy + gap), (cx, cy + arm))]
    pad = _pad(frame_size)
    return segments, (cx - arm - pad, cy - arm - pad, cx + arm + pad + 1, cy + arm + pad + 1)


def overlay_regions(frame_size: tuple[int, int], lines: dict[str, list[str]]) -> list[Rect]:
    """The rects outside which `draw_overlay(frame, lines)` leaves every pixel as it was."""
    return [rect for _, _, rect in text_layout(frame_size, lines)] + [crosshair(frame_size)[1]]


def draw_overlay(frame: np.ndarray, lines: dict[str, list[str]]) -> np.ndarray:
    """Array[H, W, 3] uint8 with `lines` burnt in and the centre crosshair: white glyphs in a dark outline.
    The outline is the glyphs' mask dilated (stroke widths do not grow with thickness in every OpenCV)."""
    size = frame.shape[:2]
    scale, stroke, outline = _font(size)
    glyphs = np.zeros(size, np.uint8)
    for a, b in crosshair(size)[0]:
        cv2.line(glyphs, a, b, 255, stroke, cv2.LINE_AA)
    for text, origin, _ in text_layout(size, lines):
        cv2.putText(glyphs, text, origin, FONT, scale, 255, stroke, cv2.LINE_AA)
    halo = cv2.dilate(glyphs, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * outline + 1, 2 * outline + 1)))
    out = frame.copy()
    for x1, y1, x2, y2 in overlay_regions(size, lines):
        # each pixel from the source and its masks alone, so rects that overlap agree where they do
        crop = np.s_[max(y1, 0):max(y2, 0), max(x1, 0):max(x2, 0)]
        pixels = frame[crop].astype(np.float32)
        for mask, colour in ((halo, DARK), (glyphs, WHITE)):
            alpha = mask[crop][..., None].astype(np.float32) / 255
            pixels = pixels * (1 - alpha) + np.float32(colour) * alpha
        out[crop] = np.round(pixels).astype(np.uint8)
    return out


def shift_frame(frame: np.ndarray, index: int, params: ShiftParams, fps: float) -> np.ndarray:
    """Array[H, W, 3] uint8 frame `index` of a video -> Array[s*H, s*W, 3] uint8 (s = `params.scale`) as
    the other camera shows it: upscaled, toned, noisy, with the overlay."""
    out = add_noise(apply_tone(upscale(frame, params.scale), params), params.noise_sigma,
                    zlib.crc32(f"{params.noise_seed},{index}".encode()) % 2**31)
    return draw_overlay(out, telemetry(params, index, fps))
