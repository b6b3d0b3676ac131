"""Synthetic drone videos in the Dogfight format, for tests, demos and what-does-time-add studies.

Each video is a moving camera (pan, tilt, jitter, zoom) over a sky with clouds, a horizon and
ground clutter, with 1-3 drones of 4-40 px moving erratically (motion-blurred, low contrast) and
bird-like distractors (flapping V shapes, unlabelled). Boxes are read off the rendered drone masks,
so they sit on the drone pixels. Difficulty:

- `easy`: large, high-contrast drones, no birds.
- `normal`: the full range of sizes and contrasts, with birds.
- `temporal`: tiny drones drawn exactly like dozens of static specks fixed to the sky; in one frame
  a drone is one speck among many, over T frames it is the speck that moves against the others.

Everything is drawn from `numpy.random.default_rng((seed, video))`, so a seed gives the same files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from ..errors import DataError
from .formats.dogfight import write_dogfight
from .sprites import bird, motion_blur, paste, quadcopter, random_walk, smooth_noise, speck
from .synthetic_config import SynthConfig

_WORLD = 1.6  # world canvas side relative to the frame: room for the camera to pan and zoom


@dataclass
class _Mover:
    """A drone or bird: per-frame centre and velocity (frame px), size (px) and look."""

    pos: np.ndarray
    vel: np.ndarray
    size: np.ndarray
    delta: float
    angle: float
    exposure: float


def _world(rng: np.random.Generator, shape: tuple[int, int], difficulty: str) -> np.ndarray:
    """The scene the camera looks at: sky gradient, clouds, tree line, textured ground (BGR float32)."""
    hh, ww = shape
    horizon = rng.uniform(0.6, 0.9) * hh
    frac = np.clip(np.arange(hh, dtype=np.float32) / horizon, 0, 1)[:, None, None]
    top, low = np.array([205, 160, 120], np.float32), np.array([235, 220, 205], np.float32)
    world = np.broadcast_to(top * (1 - frac) + low * frac, (hh, ww, 3)).copy()
    clouds = np.clip((smooth_noise(rng, shape, max(4, hh // 5)) - 0.1) * 1.5, 0, 1)[..., None]
    world += clouds * (250 - world) * rng.uniform(0.3, 0.8)
    treeline = horizon - np.abs(smooth_noise(rng, (1, ww), 6)[0]) * hh * 0.06
    ground = np.arange(hh)[:, None] >= treeline[None, :]
    texture = smooth_noise(rng, shape, 6)[..., None] * 25 + rng.normal(0, 6, (hh, ww, 1))
    earth = np.array([70, 95, 80], np.float32) * rng.uniform(0.7, 1.2) + texture
    world[ground] = earth[ground]
    for _ in range(int(ww * 0.05)):  # bushes, posts and rocks: ground clutter
        x, y = int(rng.integers(0, ww)), int(rng.uniform(horizon, hh))
        cv2.circle(
            world, (x, y), int(rng.integers(1, 5)), tuple(float(v) for v in rng.uniform(30, 140, 3)), -1
        )
    if difficulty == "temporal":
        for _ in range(int(ww * hh / 4000)):  # decoys drawn exactly like the drones, fixed to the sky
            paste(world, speck(rng.uniform(3, 6)), rng.uniform((0, 0), (ww, horizon)), -rng.uniform(20, 40))
    return world


def _camera(
    rng: np.random.Generator, frames: int, world: tuple[int, int], frame: tuple[int, int], difficulty: str
) -> np.ndarray:
    """Per frame (centre x, centre y, zoom): pan, tilt, shake and zoom, kept inside the world."""
    t = np.arange(frames, dtype=np.float64)
    zoom_swing = 0.02 if difficulty == "temporal" else 0.08
    zoom = rng.uniform(1.0, 1.15) * (
        1
        + rng.uniform(0, zoom_swing)
        * np.sin(2 * np.pi * t / rng.uniform(40, 120) + rng.uniform(0, 2 * np.pi))
    )
    pan = rng.choice([-1, 1]) * rng.uniform(0.5, 2.0) * t
    tilt = rng.uniform(-0.6, 0.6) * t + 3 * np.sin(2 * np.pi * t / rng.uniform(30, 90))
    shake = np.cumsum(rng.normal(0, 0.5, (frames, 2)), axis=0) + rng.normal(0, 0.6, (frames, 2))
    cx, cy = world[1] / 2 + pan + shake[:, 0], world[0] / 2 + tilt + shake[:, 1]
    half_w, half_h = frame[1] / 2 / zoom, frame[0] / 2 / zoom
    # Bounce off the world's edges instead of leaving it.
    cx = half_w + np.abs((cx - half_w) % (2 * (world[1] - 2 * half_w)) - (world[1] - 2 * half_w))
    cy = half_h + np.abs((cy - half_h) % (2 * (world[0] - 2 * half_h)) - (world[0] - 2 * half_h))
    return np.stack([cx, cy, zoom], axis=1)


def _movers(rng: np.random.Generator, cfg: SynthConfig, count: int, bird: bool) -> list[_Mover]:
    w, h = cfg.size
    movers = []
    for _ in range(count):
        if bird:
            size0, speed, turn = rng.uniform(5, 20), rng.uniform(1, 3), 0.01
        elif cfg.difficulty == "easy":
            size0, speed, turn = rng.uniform(12, 40), rng.uniform(1, 3), 0.03
        elif cfg.difficulty == "temporal":
            size0, speed, turn = rng.uniform(4, 6), rng.uniform(1, 2.5), 0.05
        else:
            size0, speed, turn = math.exp(rng.uniform(math.log(4), math.log(40))), rng.uniform(1.5, 4), 0.05
        pos, vel = random_walk(
            rng,
            cfg.frames,
            rng.uniform((0.15 * w, 0.15 * h), (0.85 * w, 0.85 * h)),
            speed,
            turn,
            (0.05 * w, 0.05 * h, 0.95 * w, 0.95 * h),
        )
        growth = np.exp(rng.uniform(-0.5, 0.5) * np.arange(cfg.frames) / max(cfg.frames, 1))
        size = np.clip(size0 * growth, 4, 40) if not bird else np.full(cfg.frames, size0)
        strength = {"easy": (60, 90), "normal": (15, 60), "temporal": (20, 40)}[cfg.difficulty]
        delta = rng.uniform(*strength) * (1 if rng.random() < 0.2 and cfg.difficulty == "normal" else -1)
        movers.append(_Mover(pos, vel, size, float(delta), rng.uniform(0, np.pi), rng.uniform(0.5, 1.0)))
    return movers


class SyntheticVideo:
    """One synthetic video; `render(t)` draws frame t (deterministic, in any order)."""

    def __init__(self, cfg: SynthConfig, index: int) -> None:
        self.cfg, self.index = cfg, index
        rng = np.random.default_rng([cfg.seed, index])
        w, h = cfg.size
        world_shape = (int(h * _WORLD), int(w * _WORLD))
        self.world = _world(rng, world_shape, cfg.difficulty)
        self.camera = _camera(rng, cfg.frames, world_shape, (h, w), cfg.difficulty)
        self.drones = _movers(rng, cfg, int(rng.integers(1, 4)), bird=False)
        birds = 0 if cfg.difficulty == "easy" else int(rng.integers(0, 4))
        self.birds = _movers(rng, cfg, birds, bird=True)

    def render(self, t: int, with_drones: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Frame `t` as (Array[H, W, 3] uint8 BGR, Array[n, 4] float32 xyxy px drone boxes).

        With `with_drones=False` the same frame is drawn without drones (and without boxes).
        """
        w, h = self.cfg.size
        cx, cy, zoom = self.camera[t]
        view = np.array([[zoom, 0, w / 2 - zoom * cx], [0, zoom, h / 2 - zoom * cy]])
        image = cv2.warpAffine(self.world, view, (w, h), flags=cv2.INTER_LINEAR)
        for b in self.birds:
            mask = bird(b.size[t], 2 * np.pi * t / 8 + b.angle)
            paste(image, motion_blur(mask, b.vel[t] * b.exposure), b.pos[t], b.delta)
        boxes = []
        for d in self.drones if with_drones else []:
            mask = speck(d.size[t]) if self.cfg.difficulty == "temporal" else quadcopter(d.size[t], d.angle)
            box = paste(image, motion_blur(mask, d.vel[t] * d.exposure), d.pos[t], d.delta)
            if box is not None and min(box[2] - box[0], box[3] - box[1]) >= 2:
                boxes.append(box)
        sigma = {"easy": 1.0, "normal": 3.0, "temporal": 2.0}[self.cfg.difficulty]
        image += (
            np.random.default_rng([self.cfg.seed, self.index, t])
            .normal(0, sigma, image.shape)
            .astype(np.float32)
        )
        return np.clip(image, 0, 255).astype(np.uint8), np.asarray(boxes, np.float32).reshape(-1, 4)


def _splits(names: list[str]) -> dict[str, list[str]]:
    """About 60/20/20 train/val/test by video, at least one each; fewer than 3 videos serve every split."""
    if len(names) < 3:
        return {"train": names, "val": names, "test": names}
    n_eval = max(1, round(len(names) * 0.2))
    return {"train": names[: -2 * n_eval], "val": names[-2 * n_eval : -n_eval], "test": names[-n_eval:]}


def write_synthetic(out_dir: str | Path, cfg: SynthConfig) -> Path:
    """Write a Dogfight-format dataset: `synth_NNN.mp4` + `synth_NNN.txt` per video, and `data.yaml`.

    Returns:
        The path of the data YAML (root `.`, names [drone], train/val/test by video).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    w, h = cfg.size
    files = []
    for i in range(cfg.videos):
        video, name = SyntheticVideo(cfg, i), f"synth_{i:03d}"
        writer = cv2.VideoWriter(str(out / f"{name}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), cfg.fps, (w, h))
        if not writer.isOpened():
            raise DataError(f"{out / name}.mp4: OpenCV cannot write mp4 (no mp4v encoder in this build?)")
        boxes = {}
        for t in range(cfg.frames):
            frame, boxes[t] = video.render(t)
            writer.write(frame)
        writer.release()
        write_dogfight(out / f"{name}.txt", boxes)
        files.append(f"{name}.mp4")
    spec = {"format": "dogfight", "root": ".", "names": ["drone"], **_splits(files)}
    path = out / "data.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path
