"""DistributedDataParallel set-up from torchrun's environment (nccl on GPU, gloo on CPU)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    """Rank of this process, number of processes, and the device it trains on."""

    rank: int
    world_size: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def resolve_device(spec: str | None) -> torch.device:
    """`cpu`, `cuda`, `0` or `0,1` (the first id is used by a single process); default CUDA if present."""
    if not spec:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if spec == "cpu":
        return torch.device("cpu")
    first = spec.split(",")[0]
    return torch.device(f"cuda:{first}" if first.isdigit() else spec)


def setup_distributed(device_spec: str | None) -> DistInfo:
    """Join the torchrun process group when launched by torchrun; otherwise a single process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        return DistInfo(0, 1, resolve_device(device_spec))
    rank, local_rank = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() and device_spec != "cpu"
    if use_cuda:
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo")
    return DistInfo(rank, world, torch.device(f"cuda:{local_rank}") if use_cuda else torch.device("cpu"))


def cleanup_distributed() -> None:
    if dist.is_initialized():
        dist.destroy_process_group()


def mean_over_processes(value: torch.Tensor) -> torch.Tensor:
    """Mean of a scalar tensor over all processes (no gradient flows through it)."""
    value = value.detach().clone()
    dist.all_reduce(value)
    return value / dist.get_world_size()
