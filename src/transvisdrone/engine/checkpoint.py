"""Training checkpoints: written atomically with `torch.save`, read back without `torch.load`.

`last.ckpt` may come from anyone (a shared run folder), so it is read by
`weights.torch_checkpoint.read_torch_checkpoint`, which rebuilds tensors and plain values only, and its
layout, configs, model tensor shapes and run state are checked before a model is built from it
(`resume_checks`), all before `train --resume` uses any of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from ..config import ModelConfig, from_dict
from ..errors import WeightsError, one_line, reading
from ..models import build_model
from ..weights.format import atomic_write
from ..weights.safetensors_file import meta_shapes
from ..weights.torch_checkpoint import read_torch_checkpoint
from .resume_checks import check_optimizer_state, check_run_state, check_scaler_state, reference_optimizer
from .train_config import TrainConfig


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Write `state` (tensors, numbers, strings, lists, dicts only) to `path` via a temp file + rename."""
    atomic_write(path, lambda tmp: torch.save(state, tmp))


#: Top-level entries of a checkpoint written by `Trainer.state`, and their types.
CHECKPOINT_LAYOUT: dict[str, type | tuple[type, ...]] = {
    "epoch": int, "best_ap": (int, float), "model": dict, "model_config": str, "optimizer": dict,
    "scaler": dict, "rng": dict, "train_config": dict, "data_yaml": str,
}


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint written by `save_checkpoint`, refusing pickled code and foreign layouts.

    Raises:
        WeightsError: A missing, corrupt or hostile file, a wrong layout, invalid configs, or model
            tensors that do not match the stored model config.
    """
    with reading(path, WeightsError, "training checkpoint"):
        state = read_torch_checkpoint(path)
        if not isinstance(state, dict) or not all(isinstance(key, str) for key in state):
            raise WeightsError(f"{path}: not a transvisdrone training checkpoint (holds a {type(state).__name__})")
        for key, kind in CHECKPOINT_LAYOUT.items():
            if not isinstance(state.get(key), kind):
                raise WeightsError(f"{path}: not a transvisdrone training checkpoint ({key!r} missing or "
                                   f"of type {type(state.get(key)).__name__})")
        try:
            cfg = ModelConfig.from_json(state["model_config"])
            train_cfg = from_dict(TrainConfig, state["train_config"])
        except Exception as err:  # noqa: BLE001 - config validation's boundary: say which part is wrong
            raise WeightsError(f"{path}: invalid configuration in the checkpoint: {one_line(str(err))}") from None
        check_run_state(path, state, meta_shapes(lambda: build_model(cfg)))
        check_optimizer_state(path, state["optimizer"], reference_optimizer(cfg, train_cfg))
        check_scaler_state(path, state["scaler"])
        return state


def rng_state() -> dict[str, Any]:
    """Torch CPU (and CUDA) random states; NumPy/Python RNGs are not used by the training loop."""
    state = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
