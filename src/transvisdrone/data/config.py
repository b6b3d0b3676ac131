"""Data and augmentation settings.

Defaults follow the reference recipe (the authors' `hyp.VisDrone.yaml`): HSV gains (0.4, 0.3, 0.5),
rotation 0.2 degrees, scale +-0.4, no translation or shear, horizontal flip 0.5, mosaic 1.0, and
temporal skip 0 (stride 1).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import from_dict
from ..errors import ConfigError

ON_ERROR = ("raise", "skip")


def default_cache_dir() -> str:
    """Where decoded-frame caches live: `$TRANSVISDRONE_CACHE` or `~/.cache/transvisdrone/frames`."""
    env = os.environ.get("TRANSVISDRONE_CACHE")
    return env if env else str(Path.home() / ".cache" / "transvisdrone" / "frames")


@dataclass
class AugmentConfig:
    """Temporally consistent augmentation (paper Sec. III-A). Probabilities are per clip.

    Attributes:
        consistent: One parameter draw per clip applied to all T frames; False draws per frame
            (the "inconsistent" arm of the paper's Table VI).
        mosaic: Probability of a 2x2 mosaic of four clips.
        degrees: Rotation range, +-degrees.
        translate: Translation range, +- fraction of the input size.
        scale: Scale range, 1 +- scale.
        shear: Shear range, +-degrees.
        perspective: Perspective range, +- per pixel (YOLOv5's units; 0.001 is strong).
        hsv_h: Hue gain range, 1 +- hsv_h.
        hsv_s: Saturation gain range, 1 +- hsv_s.
        hsv_v: Value (brightness) gain range, 1 +- hsv_v.
        flip_lr: Probability of a horizontal flip.
        blur: Probability of a box blur with an odd kernel of 3..blur_kernel px.
        blur_kernel: Largest blur kernel, px.
        cutout: Probability of cutting out random rectangles (same place on every frame).
        cutout_max_boxes: Largest number of cutout rectangles.
        invert: Probability of inverting a grey (thermal) clip's intensities, white-hot to black-hot;
            colour frames are left as they are.
        gamma: Gamma range: intensities v -> 255 (v / 255) ** g with log2 g uniform in +-gamma
            (another sensor's contrast curve).
    """

    consistent: bool = True
    mosaic: float = 1.0
    degrees: float = 0.2
    translate: float = 0.0
    scale: float = 0.4
    shear: float = 0.0
    perspective: float = 0.0
    hsv_h: float = 0.4
    hsv_s: float = 0.3
    hsv_v: float = 0.5
    flip_lr: float = 0.5
    blur: float = 0.01
    blur_kernel: int = 7
    cutout: float = 0.0
    cutout_max_boxes: int = 4
    invert: float = 0.0
    gamma: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mosaic", "flip_lr", "blur", "cutout", "invert"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"augment.{name} is a probability in [0, 1], got {value}")
        for name in ("degrees", "translate", "scale", "shear", "perspective", "hsv_h", "hsv_s", "hsv_v", "gamma"):
            if getattr(self, name) < 0:
                raise ConfigError(f"augment.{name} must be >= 0, got {getattr(self, name)}")
        if self.scale >= 1:
            raise ConfigError(f"augment.scale must be < 1 (scale range is 1 +- scale), got {self.scale}")
        if self.cutout_max_boxes < 1:
            raise ConfigError(f"augment.cutout_max_boxes must be >= 1, got {self.cutout_max_boxes}")
        if self.blur_kernel < 3:
            raise ConfigError(f"augment.blur_kernel must be >= 3, got {self.blur_kernel}")

    @classmethod
    def off(cls) -> AugmentConfig:
        """No augmentation at all (letterbox only)."""
        return cls(
            mosaic=0.0,
            degrees=0.0,
            scale=0.0,
            hsv_h=0.0,
            hsv_s=0.0,
            hsv_v=0.0,
            flip_lr=0.0,
            blur=0.0,
            cutout=0.0,
        )


@dataclass
class DataConfig:
    """How clips are sampled and prepared.

    Attributes:
        img_size: Square network input side, px (a multiple of 32).
        max_skip: Training draws a stride from 1..max_skip+1 per sample (the authors' skip rate).
        eval_every: Evaluation scores every k-th frame (the Dogfight protocol uses 4).
        negative_fraction: Share of training samples whose frame of interest is a frame known to
            hold no target (negative videos, empty label entries); 0 uses none.
        unlabelled_fraction: Share of training samples whose frame of interest has no annotation
            at all (e.g. frames left out of a Dogfight file); their boxes are taken as empty.
        hard_negatives: Optional hard-negative list (CSV of video,frame,score, written by
            `transvisdrone data hard-negatives`): drone-free frames on which a detector raised
            false alarms.
        hard_negative_share: Share of the negative draws taken from `hard_negatives`' frames.
        epoch_size: Frames of interest per training epoch, drawn anew each epoch from the
            positive and background frames (without replacement); None uses them all. Keeps
            epochs short on long videos, where neighbouring frames are near duplicates.
        cache_dir: Folder for decoded-frame caches of video files; None decodes on the fly.
        cache_max_side: If set, cached frames are stored shrunk to this longer side (at least
            `img_size`): a cache at training resolution, a fraction of a full-size one on disk.
        native_windows: Train on windows of at most img_size x img_size cut from the frames at
            their own scale (`windows.py`) instead of whole frames shrunk to img_size, so small
            objects keep their pixels; the detector is then run at each video's own resolution
            (`eval_settings(img_size=None)`). Frames come at their stored scale, so `cache_max_side` must
            not shrink them (set it to the largest frame side, or leave it unset).
        on_error: "raise" stops at the first bad video or box; "skip" drops it with a warning count.
        seed: Base seed of all sampling and augmentation draws.
        augment: Augmentation strengths.
    """

    img_size: int = 640
    max_skip: int = 0
    eval_every: int = 1
    negative_fraction: float = 0.0
    unlabelled_fraction: float = 0.0
    hard_negatives: str | None = None
    hard_negative_share: float = 0.5
    epoch_size: int | None = None
    cache_dir: str | None = field(default_factory=default_cache_dir)
    cache_max_side: int | None = None
    native_windows: bool = False
    on_error: str = "raise"
    seed: int = 0
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self) -> None:
        if isinstance(self.augment, dict):
            self.augment = from_dict(AugmentConfig, self.augment)
        if self.img_size < 32 or self.img_size % 32:
            raise ConfigError(f"img_size must be a positive multiple of 32, got {self.img_size}")
        if self.max_skip < 0 or self.eval_every < 1:
            raise ConfigError(
                f"need max_skip >= 0 and eval_every >= 1, got {self.max_skip}, {self.eval_every}"
            )
        if self.epoch_size is not None and self.epoch_size < 1:
            raise ConfigError(f"epoch_size must be >= 1 or null, got {self.epoch_size}")
        shares = (self.negative_fraction, self.unlabelled_fraction)
        if min(shares) < 0 or sum(shares) >= 1:
            raise ConfigError(
                f"negative_fraction and unlabelled_fraction must be >= 0 and sum to < 1, got {shares}"
            )
        if not 0 <= self.hard_negative_share <= 1:
            raise ConfigError(f"hard_negative_share must be in [0, 1], got {self.hard_negative_share}")
        if self.hard_negatives is not None and not self.negative_fraction:
            raise ConfigError("hard_negatives needs negative_fraction > 0 (hard negatives replace part of those draws)")
        if self.cache_max_side is not None and self.cache_max_side < self.img_size:
            raise ConfigError(f"cache_max_side ({self.cache_max_side}) must be at least img_size ({self.img_size})")
        if self.on_error not in ON_ERROR:
            raise ConfigError(f"on_error must be one of {', '.join(ON_ERROR)}, got {self.on_error!r}")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> DataConfig:
        """Build from a mapping (e.g. a YAML section), refusing unknown keys."""
        return from_dict(cls, values)
