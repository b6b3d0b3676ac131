"""Configuration dataclasses and YAML helpers.

`ModelConfig` fully describes a network: it is stored as JSON metadata inside every weights file,
so a model can be rebuilt from its weights alone.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

from .errors import ConfigError, reading
from .json_file import parse_json
from .object_bounds import check_expanded_size

#: YOLOv5 v6.0 (depth multiple, width multiple) per scale.
SCALES: dict[str, tuple[float, float]] = {
    "n": (0.33, 0.25),
    "s": (0.33, 0.50),
    "m": (0.67, 0.75),
    "l": (1.00, 1.00),
    "x": (1.33, 1.25),
}

#: YOLOv5 COCO anchors in input pixels, (w, h) pairs per level P3, P4, P5.
COCO_ANCHORS: tuple[tuple[float, ...], ...] = (
    (10, 13, 16, 30, 33, 23),
    (30, 61, 62, 45, 59, 119),
    (116, 90, 156, 198, 373, 326),
)

#: Anchors for the optional P2/4 level (YOLOv5 p2 model), in input pixels.
P2_ANCHORS: tuple[float, ...] = (4, 5, 8, 10, 13, 16)

#: Detection heads: YOLOv5's anchor-based head (the paper's, `models.head`) and an anchor-free
#: decoupled head (`models.anchor_free_head`).
HEADS: tuple[str, ...] = ("yolov5", "anchor_free")


@dataclass
class TemporalConfig:
    """Settings of the Video-Swin block applied per detection level (paper Sec. III-C).

    Attributes:
        window_size: Attention window (t, h, w); t = 0 means "all T frames".
        shift_size: Shift of the second (SW-MSA) layer, (t, h, w).
        depth: Number of Swin layers per level; even layers are W-MSA, odd layers SW-MSA.
        head_dim: Channels per attention head; heads = max(1, C // head_dim).
        mlp_ratio: Hidden width of the MLP relative to the embedding width.
        drop_path: Stochastic-depth rate of every layer.
        causal: If true a frame attends only to itself and earlier frames.
        temporal_dim: If set, run the block at this width with 1x1 projections in and out
            (residual around the projected block); None runs at the level's full width.
    """

    window_size: tuple[int, int, int] = (0, 8, 8)
    shift_size: tuple[int, int, int] = (0, 4, 4)
    depth: int = 2
    head_dim: int = 64
    mlp_ratio: float = 4.0
    drop_path: float = 0.1
    causal: bool = False
    temporal_dim: int | None = None


@dataclass
class ModelConfig:
    """The whole network: YOLOv5 v6.0 backbone/neck/head plus temporal blocks.

    Attributes:
        scale: One of ``n s m l x``; sets `depth_multiple` and `width_multiple`.
        num_frames: Clip length T (>= 1). With T = 1 the model is exactly YOLOv5.
        num_classes: Number of object classes.
        names: Class names, one per class (default "drone" for one class).
        anchors: Per level, flat (w, h) pairs in input pixels (unused by the anchor-free head).
        p2: Add a fourth, stride-4 detection level for tiny objects (as for AOT).
        temporal: Settings of the Video-Swin blocks.
        head: ``yolov5``: YOLOv5's anchor-based head, the paper's (default); ``anchor_free``: a
            decoupled anchor-free head with distribution box outputs, trained with task-aligned
            assignment (`models.anchor_free_head`, `anchor_free_loss`).
    """

    scale: str = "s"
    num_frames: int = 5
    num_classes: int = 1
    names: list[str] | None = None
    anchors: list[list[float]] | None = None
    p2: bool = False
    temporal: TemporalConfig = field(default_factory=TemporalConfig)
    depth_multiple: float | None = None
    width_multiple: float | None = None
    head: str = "yolov5"

    def __post_init__(self) -> None:
        if isinstance(self.temporal, dict):
            self.temporal = from_dict(TemporalConfig, self.temporal)
        if not isinstance(self.temporal, TemporalConfig) or not all(
                isinstance(v, list | tuple) for v in (self.temporal.window_size, self.temporal.shift_size)):
            raise ConfigError(f"temporal must be a mapping with (t, h, w) window_size and shift_size, "
                              f"got {self.temporal!r:.80}")
        self.temporal.window_size = tuple(self.temporal.window_size)
        self.temporal.shift_size = tuple(self.temporal.shift_size)
        if not isinstance(self.scale, str) or self.scale not in SCALES:
            raise ConfigError(f"model scale must be one of {' '.join(SCALES)}, got {self.scale!r}")
        depth, width = SCALES[self.scale]
        self.depth_multiple = depth if self.depth_multiple is None else self.depth_multiple
        self.width_multiple = width if self.width_multiple is None else self.width_multiple
        check_model_limits(self)
        if self.names is None:
            self.names = ["drone"] if self.num_classes == 1 else [f"class{i}" for i in range(self.num_classes)]
        if not isinstance(self.names, list) or not all(isinstance(n, str) for n in self.names):
            raise ConfigError(f"names must be a list of strings, got {self.names!r:.80}")
        if len(self.names) != self.num_classes:
            raise ConfigError(f"{len(self.names)} class names given for num_classes={self.num_classes}")
        if self.anchors is None:
            levels = ([list(P2_ANCHORS)] if self.p2 else []) + [list(a) for a in COCO_ANCHORS]
            self.anchors = levels
        if not (isinstance(self.anchors, list | tuple) and all(
                isinstance(a, list | tuple) and len(a) <= MAX_ANCHOR_VALUES and all(is_number(v) for v in a)
                for a in self.anchors)):
            raise ConfigError(f"anchors must be lists of at most {MAX_ANCHOR_VALUES} numbers per level")
        self.anchors = [[float(v) for v in level] for level in self.anchors]
        if len(self.anchors) != self.num_levels:
            raise ConfigError(f"{self.num_levels} detection levels need {self.num_levels} anchor lists, "
                              f"got {len(self.anchors)}")
        if len({len(a) for a in self.anchors}) != 1 or len(self.anchors[0]) % 2:
            raise ConfigError("every level needs the same number of (w, h) anchor pairs")
        if len(self.temporal.window_size) != 3 or len(self.temporal.shift_size) != 3:
            raise ConfigError("temporal window_size and shift_size are (t, h, w) triples")

    def class_indices(self, classes: Sequence[int | str] | None) -> tuple[int, ...] | None:
        """Indices of `classes`, given by name (`drone`) or index (`0`, also as text); None stays None.

        Raises:
            ConfigError: A class the model does not have.
        """
        if classes is None:
            return None
        indices = []
        for c in classes:
            text = str(c)
            index = self.names.index(text) if text in self.names else int(text) if text.isdigit() else -1
            if not 0 <= index < self.num_classes:
                raise ConfigError(f"class {c!r} is not one of the model's classes {self.names} (or their indices)")
            indices.append(index)
        return tuple(indices)

    @property
    def num_levels(self) -> int:
        return 4 if self.p2 else 3

    @property
    def strides(self) -> tuple[int, ...]:
        return (4, 8, 16, 32) if self.p2 else (8, 16, 32)

    @classmethod
    def preset(cls, scale: str, **overrides: Any) -> ModelConfig:
        """A config for YOLOv5 scale `scale` (``n s m l x``) with optional field overrides."""
        return cls(scale=scale, **overrides)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> ModelConfig:
        return from_dict(cls, parse_json(text))


#: Bounds of a `ModelConfig`: anything beyond them is refused before a module is built, so that a
#: hostile weights file cannot make the model allocate tens of gigabytes.
MAX_FRAMES = 64
MAX_CLASSES = 10_000
MAX_MULTIPLE = 4.0
MAX_ANCHOR_VALUES = 32


def is_number(value: Any) -> bool:
    """A JSON / YAML number: int or float, not bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def is_int(value: Any, low: int, high: int) -> bool:
    """An int (not bool) in low..high."""
    return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high


def check_model_limits(cfg: ModelConfig) -> None:
    """Refuse wrong types and out-of-range sizes in `cfg` with one clear message (ConfigError)."""
    t = cfg.temporal
    checks = [
        (is_int(cfg.num_frames, 1, MAX_FRAMES), f"num_frames must be an integer in 1..{MAX_FRAMES}", cfg.num_frames),
        (is_int(cfg.num_classes, 1, MAX_CLASSES), f"num_classes must be an integer in 1..{MAX_CLASSES}",
         cfg.num_classes),
        (isinstance(cfg.p2, bool), "p2 must be true or false", cfg.p2),
        (isinstance(cfg.head, str) and cfg.head in HEADS, f"head must be one of {', '.join(HEADS)}", cfg.head),
        (is_number(cfg.depth_multiple) and 0 < cfg.depth_multiple <= MAX_MULTIPLE,
         f"depth_multiple must be a number in (0, {MAX_MULTIPLE}]", cfg.depth_multiple),
        (is_number(cfg.width_multiple) and 0 < cfg.width_multiple <= MAX_MULTIPLE,
         f"width_multiple must be a number in (0, {MAX_MULTIPLE}]", cfg.width_multiple),
        (all(is_int(v, 0, 256) for v in (*t.window_size, *t.shift_size)),
         "temporal window_size and shift_size must hold integers in 0..256", (t.window_size, t.shift_size)),
        (is_int(t.depth, 0, 32), "temporal depth must be an integer in 0..32", t.depth),
        (is_int(t.head_dim, 1, 4096), "temporal head_dim must be an integer in 1..4096", t.head_dim),
        (is_number(t.mlp_ratio) and 0 < t.mlp_ratio <= 16, "temporal mlp_ratio must be in (0, 16]", t.mlp_ratio),
        (is_number(t.drop_path) and 0 <= t.drop_path < 1, "temporal drop_path must be in [0, 1)", t.drop_path),
        (isinstance(t.causal, bool), "temporal causal must be true or false", t.causal),
        (t.temporal_dim is None or is_int(t.temporal_dim, 1, 4096), "temporal temporal_dim must be null or an "
         "integer in 1..4096", t.temporal_dim),
    ]
    for ok, message, value in checks:
        if not ok:
            raise ConfigError(f"{message}, got {value!r:.80}")


T = TypeVar("T")


def from_dict(cls: type[T], values: dict[str, Any]) -> T:
    """Build dataclass `cls` from `values`, refusing unknown keys with a clear message."""
    if not isinstance(values, dict):
        raise ConfigError(f"{cls.__name__} must be a mapping, got {type(values).__name__}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"unknown {cls.__name__} key(s): {', '.join(unknown)}; "
                          f"known keys: {', '.join(sorted(known))}")
    return cls(**values)


#: A YAML file's values, walked as a tree, may number at most this many times its characters.
YAML_EXPANSION = 4


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping, with errors that name the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: file not found")
    with reading(path, ConfigError, "YAML file"):
        text = path.read_text()
        data = yaml.safe_load(text)
        check_expanded_size(data, YAML_EXPANSION * len(text) + 10_000)  # aliases may share, not multiply
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data
