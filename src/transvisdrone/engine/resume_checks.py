"""Checks of every part of a `last.ckpt` that `train --resume` uses, before it uses any of it.

A run folder may come from anyone, so beyond the model tensors (`checkpoint.load_checkpoint`)
the run state (epoch, best AP, seconds, RNG states, the point inside an epoch, the EMA copy) is
checked by type and range, and the optimizer and gradient-scaler states against the ones a fresh
run of the same model builds (`reference_optimizer`, on the `meta` device): the same groups of the
same parameters, state tensors shaped like their parameters, finite numbers. PyTorch's own
`load_state_dict` would otherwise fail deep inside (or worse, copy a tensor of any shape) on a file
that is merely wrong.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from ..config import ModelConfig, is_int, is_number
from ..errors import WeightsError
from ..models import build_model
from .optim import adam_optimizer
from .setup import freeze_norm_layers
from .train_config import TrainConfig

#: Largest epoch or batch index a run may have reached.
MAX_STEP = 10**9
#: Most CUDA generator states a checkpoint may hold.
MAX_DEVICES = 64
#: The entries of an enabled `torch.amp.GradScaler`'s state.
SCALER_STATE = {"scale", "growth_factor", "backoff_factor", "growth_interval", "_growth_tracker"}
#: Names of the per-parameter state tensors of Adam and AdamW.
ADAM_STATE = {"step", "exp_avg", "exp_avg_sq", "max_exp_avg_sq"}


def _refuse(path: str | Path, what: str) -> WeightsError:
    return WeightsError(f"{path}: not a transvisdrone training checkpoint ({what})")


def _check_tensor_dict(path: str | Path, entry: str, tensors: Any, shapes: dict[str, tuple[int, ...]]) -> None:
    """`tensors` must map exactly the names of `shapes` to tensors of those shapes."""
    if not isinstance(tensors, dict) or not all(isinstance(k, str) for k in tensors):
        raise _refuse(path, f"{entry!r} is not a mapping of tensor names")
    if set(tensors) != set(shapes) or any(not isinstance(v, torch.Tensor) or tuple(v.shape) != shapes[k]
                                          for k, v in tensors.items()):
        raise _refuse(path, f"{entry!r} does not hold the model's tensors with their shapes")


def _check_rng(path: str | Path, entry: str, rng: Any) -> None:
    """An RNG state as `checkpoint.rng_state` writes it: the CPU generator's bytes, optionally CUDA's."""
    if not isinstance(rng, dict) or "torch" not in rng or not set(rng) <= {"torch", "cuda"} \
            or not isinstance(rng.get("cuda", []), list) or len(rng.get("cuda", [])) > MAX_DEVICES:
        raise _refuse(path, f"{entry!r} is not an RNG state")
    states = [rng["torch"], *rng.get("cuda", [])]
    if not all(isinstance(s, torch.Tensor) and s.dtype == torch.uint8 and s.dim() == 1 for s in states) \
            or rng["torch"].numel() != torch.get_rng_state().numel() or any(s.numel() > 1024 for s in states[1:]):
        raise _refuse(path, f"{entry!r} is not an RNG state (byte tensors of the generators' state sizes)")


def check_run_state(path: str | Path, state: dict, model_shapes: dict[str, tuple[int, ...]]) -> None:
    """Refuse a checkpoint whose run state is of the wrong types or out of range (WeightsError)."""
    _check_tensor_dict(path, "model", state["model"], model_shapes)
    if not is_int(state["epoch"], -1, MAX_STEP):
        raise _refuse(path, f"epoch must be an integer in -1..{MAX_STEP}")
    for key in ("best_ap", "train_seconds"):
        value = state.get(key, 0.0)
        if not is_number(value) or not math.isfinite(value):
            raise _refuse(path, f"{key!r} must be a finite number")
    if len(state["data_yaml"]) > 4096:
        raise _refuse(path, "'data_yaml' is not a path")
    _check_rng(path, "rng", state["rng"])
    ema = state.get("ema")
    if ema is not None:
        if not isinstance(ema, dict) or set(ema) != {"module", "updates"} or not is_int(ema["updates"], 0, MAX_STEP):
            raise _refuse(path, "'ema' must hold 'module' and a count of 'updates'")
        _check_tensor_dict(path, "ema", ema["module"], model_shapes)
    partial = state.get("partial")
    if partial is not None:
        if not isinstance(partial, dict) or set(partial) != {"epoch", "batches", "rng"} \
                or not is_int(partial["epoch"], 0, MAX_STEP) or not is_int(partial["batches"], 0, MAX_STEP):
            raise _refuse(path, "'partial' must hold the epoch, batch count and RNG state of a stop inside an epoch")
        _check_rng(path, "partial.rng", partial["rng"])


def _same_kind(value: Any, reference: Any) -> bool:
    """`value` is a finite number where `reference` is one, of the same kind otherwise (tuples of numbers)."""
    if reference is None:  # an unset option (`foreach`, `fused`): unset, or set to true or false
        return value is None or isinstance(value, bool)
    if isinstance(reference, bool):
        return isinstance(value, bool)
    if is_number(reference):
        return is_number(value) and math.isfinite(value)
    if isinstance(reference, tuple | list):
        return isinstance(value, tuple | list) and len(value) == len(reference) \
            and all(_same_kind(v, r) for v, r in zip(value, reference, strict=True))
    return isinstance(value, type(reference))


def check_optimizer_state(path: str | Path, saved: Any, optimizer: torch.optim.Optimizer) -> None:
    """Refuse `saved` unless it is a state of `optimizer`: the same groups over the same parameters, the
    same settings of the same kinds, and per-parameter state tensors of their parameters' shapes."""
    fresh = optimizer.state_dict()
    if not isinstance(saved, dict) or set(saved) != {"state", "param_groups"}:
        raise _refuse(path, "the optimizer state is not a mapping of 'state' and 'param_groups'")
    groups = saved["param_groups"]
    if not isinstance(groups, list) or len(groups) != len(fresh["param_groups"]):
        raise _refuse(path, "the optimizer's parameter groups are not those of this model")
    shapes: dict[int, tuple[int, ...]] = {}
    for group, ref, live in zip(groups, fresh["param_groups"], optimizer.param_groups, strict=True):
        if not isinstance(group, dict) or group.get("params") != ref["params"] \
                or not all(isinstance(k, str) for k in group):
            raise _refuse(path, "the optimizer's parameter groups are not those of this model")
        # settings another PyTorch version adds or lacks are plain values; known ones match in kind
        if not all(_same_kind(v, ref[k]) if k in ref else _same_kind(v, 0.0) or _same_kind(v, None)
                   for k, v in group.items() if k != "params"):
            raise _refuse(path, "an optimizer setting is of the wrong type or not finite")
        shapes.update({index: tuple(p.shape) for index, p in zip(ref["params"], live["params"], strict=True)})
    state = saved["state"]
    if not isinstance(state, dict) or not all(type(k) is int and k in shapes for k in state):
        raise _refuse(path, "the optimizer state names parameters this model does not have")
    for index, entry in state.items():
        if not isinstance(entry, dict) or not set(entry) <= ADAM_STATE:
            raise _refuse(path, f"the optimizer state of parameter {index} is not Adam's")
        for name, value in entry.items():
            if name == "step" and is_number(value):
                continue
            fits = isinstance(value, torch.Tensor) and value.is_floating_point() and \
                (value.numel() == 1 if name == "step" else tuple(value.shape) == shapes[index])
            if not fits:
                raise _refuse(path, f"the optimizer's {name} of parameter {index} is not a float tensor of its shape")


def check_scaler_state(path: str | Path, saved: Any) -> None:
    """Refuse a gradient-scaler state that is not empty (a run on the CPU) or `GradScaler`'s own entries,
    finite, with a positive scale."""
    if saved == {}:
        return
    if not isinstance(saved, dict) or set(saved) != SCALER_STATE \
            or not all(is_number(v) and math.isfinite(v) for v in saved.values()) or saved["scale"] <= 0:
        raise _refuse(path, f"the gradient-scaler state is not {{}} or finite {', '.join(sorted(SCALER_STATE))} "
                            f"with a positive scale")


def reference_optimizer(model_cfg: ModelConfig, train_cfg: TrainConfig) -> torch.optim.Optimizer:
    """The optimizer a run of `train_cfg` builds for the model of `model_cfg`, over `meta` tensors (no memory)."""
    with torch.device("meta"):
        model = build_model(model_cfg)
    if train_cfg.freeze_norm:
        freeze_norm_layers(model)
    return adam_optimizer(model, train_cfg.weight_decay, train_cfg.lr0, train_cfg.betas)
