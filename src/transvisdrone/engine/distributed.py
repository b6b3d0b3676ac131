"""DistributedDataParallel set-up from torchrun's environment (nccl on GPU, gloo on CPU)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    """Rank of this process, number of processes, the device it trains on, and whether it joined a
    process group (then it trains through DistributedDataParallel, even as the only process)."""

    rank: int
    world_size: int
    device: torch.device
    distributed: bool = False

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


def launched_by_torchrun() -> bool:
    """Whether torchrun (or another env:// launcher) started this process: its rendezvous variables are set."""
    return all(key in os.environ for key in ("RANK", "WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT"))


def setup_distributed(device_spec: str | None) -> DistInfo:
    """Join the torchrun process group when launched by torchrun, also as its only process (so that
    `torchrun --nproc_per_node 1` runs the nccl / DistributedDataParallel path); otherwise a single process."""
    if not launched_by_torchrun():
        return DistInfo(0, 1, resolve_device(device_spec))
    world, rank = int(os.environ["WORLD_SIZE"]), int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() and device_spec != "cpu"
    if use_cuda:
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo")
    return DistInfo(rank, world, torch.device(f"cuda:{local_rank}") if use_cuda else torch.device("cpu"), True)


def cleanup_distributed() -> None:
    if dist.is_initialized():
        dist.destroy_process_group()


def mean_over_processes(value: torch.Tensor) -> torch.Tensor:
    """Mean of a scalar tensor over all processes (no gradient flows through it)."""
    value = value.detach().clone()
    dist.all_reduce(value)
    return value / dist.get_world_size()
