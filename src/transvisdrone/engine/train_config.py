"""The training recipe: defaults follow the authors' runs (reference-implementation.md, "Loss and training")."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..config import ModelConfig, from_dict, is_int, load_yaml
from ..data.config import DataConfig
from ..errors import ConfigError
from ..loss import LossConfig

#: Integer settings and their ranges (a per-process batch of 1024 clips is beyond any GPU).
INT_RANGES = {"epochs": (1, 10**6), "batch": (1, 1024), "nominal_batch": (1, 65536), "warmup_min_iters": (0, 10**7),
              "seed": (0, 2**63 - 1), "workers": (0, 256), "val_every": (1, 10**6), "max_bad_steps": (0, 10**6)}


@dataclass
class TrainConfig:
    """Everything a run needs besides the data YAML; saved to the run folder as `config.yaml`.

    Attributes:
        epochs: Training epochs. batch: Clips per optimizer micro-step on each process.
        time_limit_h: Wall-clock budget in hours (Ultralytics' `time`), or None. After every epoch the
            run re-plans `epochs` to what fits the budget at the pace so far (the cosine schedule
            follows the new count) and ends, validating and saving, once the next epoch would not fit.
        nominal_batch: Gradients are accumulated to about this many clips per optimizer step,
            and weight decay is scaled to it (YOLOv5's `nbs`).
        lr0, lrf: Initial learning rate and final factor of the cosine schedule.
        betas: Adam betas. weight_decay: On conv/linear weights only.
        warmup_epochs, warmup_min_iters: Linear warm-up over max(epochs x batches, min iters) batches.
        ema_decay: Weight EMA decay (0 disables). ema_tau: Optimizer steps over which the decay
            ramps up, d = ema_decay (1 - exp(-steps / ema_tau)); YOLOv5's 2000 leaves a run of a few
            hundred steps with d < 0.2, an EMA in name only, so short fine-tuning runs want ~100.
        grad_clip: Max gradient norm (0 disables).
        amp: Mixed precision on CUDA. seed: Seed of the model init and the data draws.
        workers: DataLoader workers per process. val_every: Validate every k epochs.
        autoanchor: Refit anchors by k-means when best possible recall < 0.98.
        sync_bn: SyncBatchNorm under DDP. freeze_norm: Keep BatchNorm statistics and affine
            parameters fixed (fine-tuning with small per-process batches).
        max_bad_steps: Consecutive non-finite losses tolerated before stopping.
        tensorboard: Also log to TensorBoard (needs the `tensorboard` package).
        weights: Initial weights: a transvisdrone .safetensors, an official YOLOv5 .pt, or None.
    """

    epochs: int = 80
    time_limit_h: float | None = None
    batch: int = 4
    nominal_batch: int = 64
    lr0: float = 3e-4
    lrf: float = 0.12
    betas: tuple[float, float] = (0.843, 0.999)
    weight_decay: float = 3.6e-4
    warmup_epochs: float = 2.0
    warmup_min_iters: int = 1000
    ema_decay: float = 0.9999
    ema_tau: float = 2000.0
    grad_clip: float = 10.0
    amp: bool = True
    seed: int = 0
    workers: int = 2
    val_every: int = 1
    autoanchor: bool = True
    sync_bn: bool = False
    freeze_norm: bool = False
    max_bad_steps: int = 10
    tensorboard: bool = False
    weights: str | None = None
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    loss: LossConfig = field(default_factory=LossConfig)

    def __post_init__(self) -> None:
        if isinstance(self.data, dict) and "num_frames" in self.data:
            raise ConfigError("data.num_frames is not a setting: the clip length is model.num_frames (set it there "
                              "only, or with --frames)")
        for name, cls in (("model", ModelConfig), ("data", DataConfig), ("loss", LossConfig)):
            if isinstance(getattr(self, name), dict):
                setattr(self, name, from_dict(cls, getattr(self, name)))
        self.betas = tuple(self.betas)
        for name, (low, high) in INT_RANGES.items():
            if not is_int(getattr(self, name), low, high):
                raise ConfigError(f"{name} must be an integer in {low}..{high}, got {str(getattr(self, name))[:40]}")
        if self.ema_tau <= 0:
            raise ConfigError(f"ema_tau must be > 0 optimizer steps, got {self.ema_tau}")
        if self.time_limit_h is not None and self.time_limit_h <= 0:
            raise ConfigError(f"time_limit_h must be > 0 hours or null, got {self.time_limit_h}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(_plain(self.to_dict()), sort_keys=False))


def _plain(value: Any) -> Any:
    """Tuples -> lists, recursively, so the YAML stays plain."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge `override` into a copy of `base` (mappings merge, other values replace)."""
    out = dict(base)
    for key, value in override.items():
        out[key] = merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_train_config(path: str | Path | None, overrides: dict[str, Any]) -> TrainConfig:
    """Defaults <- YAML file (optional) <- command-line overrides; unknown keys raise `ConfigError`."""
    values = load_yaml(path) if path else {}
    values = merge(values, overrides)
    try:
        return from_dict(TrainConfig, values)
    except TypeError as err:
        raise ConfigError(f"{path or 'config'}: {err}") from None
