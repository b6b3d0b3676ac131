"""Optimizer parameter groups, the cosine learning-rate schedule with warm-up, and the weight EMA."""

from __future__ import annotations

import math
from copy import deepcopy

import torch
from torch import nn


def parameter_groups(model: nn.Module, weight_decay: float) -> list[dict]:
    """Weight decay on conv/linear weights only; norms, biases and the relative position bias tables are
    trained without decay (the published code left the bias tables out of every group, so they never
    trained)."""
    decay, no_decay = [], []
    for module in model.modules():
        for name, param in module.named_parameters(recurse=False):
            if not param.requires_grad:
                continue
            is_weight = name == "weight" and isinstance(module, nn.Conv2d | nn.Linear)
            (decay if is_weight else no_decay).append(param)
    groups = [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
    counted = sum(len(g["params"]) for g in groups)
    if counted != sum(1 for p in model.parameters() if p.requires_grad):
        raise RuntimeError("a trainable parameter is missing from the optimizer groups")
    return groups


def adam_optimizer(model: nn.Module, weight_decay: float, lr: float, betas: tuple[float, float]) -> torch.optim.Adam:
    """The training run's Adam over `parameter_groups(model, weight_decay)`."""
    return torch.optim.Adam(parameter_groups(model, weight_decay), lr=lr, betas=betas)


def cosine_factor(epoch: float, epochs: int, lrf: float) -> float:
    """Learning-rate factor at (fractional) `epoch`: cosine from 1 to `lrf` over `epochs`."""
    return ((1 - math.cos(epoch * math.pi / epochs)) / 2) * (lrf - 1) + 1


def learning_rate(step: int, steps_per_epoch: int, epochs: int, lr0: float, lrf: float,
                  warmup_steps: int) -> float:
    """lr at optimizer step `step`: linear warm-up from 0 to the cosine schedule, then the cosine."""
    epoch = step / max(steps_per_epoch, 1)
    lr = lr0 * cosine_factor(epoch, epochs, lrf)
    if step < warmup_steps:
        lr *= (step + 1) / warmup_steps
    return lr


class ModelEMA:
    """Exponential moving average of weights, decay ramping up as YOLOv5's: d = decay (1 - exp(-n / tau))."""

    def __init__(self, model: nn.Module, decay: float = 0.9999, tau: float = 2000.0, updates: int = 0) -> None:
        self.module = deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, updates

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        own = self.module.state_dict()
        for name, value in model.state_dict().items():
            if value.dtype.is_floating_point:
                own[name].mul_(d).add_(value.detach(), alpha=1 - d)
            else:
                own[name].copy_(value)

    def state_dict(self) -> dict:
        return {"module": self.module.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.module.load_state_dict(state["module"])
        self.updates = state["updates"]
