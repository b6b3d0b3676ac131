"""Seconds spent per stage of inference (preprocess, backbone + neck, temporal, head, NMS, verify)."""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

import torch

STAGES = ("preprocess", "backbone_neck", "temporal", "head", "nms")


class StageTimer:
    """Accumulates wall seconds per stage in `timings`, synchronising a CUDA device so that GPU work
    is counted where it happens; with `enabled=False` a stage costs nothing and is not timed."""

    def __init__(self, device: torch.device, stages: Iterable[str] = STAGES, enabled: bool = True) -> None:
        self.device, self.enabled = device, enabled
        self.timings = dict.fromkeys(stages, 0.0)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if not self.enabled:
            yield
            return
        start = time.perf_counter()
        yield
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        self.timings[name] += time.perf_counter() - start
