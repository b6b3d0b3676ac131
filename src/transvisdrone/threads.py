"""How many CPU threads PyTorch runs on, per kind of work, and how its idle threads wait.

PyTorch's CPU kernels run on an OpenMP team of one thread per core, and by default a team thread
that has finished its share spins, holding its core, while it waits for the others. When other
work shares the cores, the scheduler parks a team thread behind that work while its teammates
spin, and the frame rate collapses far beyond the share of the cores lost (on 2 cores, streaming
ran 4 times slower with one core taken and 20 times beside another PyTorch job:
`benchmarks/contention.md`). So:

- **stream** (one frame at a time: `detect`, `demo`): half the usable cores, at most 4 (1 thread
  on 2 cores, 2 on 4, 4 on 8 or 16). One frame's kernels are small and gain little from more
  threads (on 2 idle cores a second thread added 10-30 %), and the cores left free absorb other
  work before it can stall the team.
- **batch** (batches of frames: `val`, `verifier harvest`; training: `train`, `verifier train`):
  PyTorch's own default, one thread per physical core (2 on 2 cores, 16 on 16), since large
  batched kernels do use them.
- **Wait policy**: the command line sets `OMP_WAIT_POLICY=PASSIVE` before PyTorch starts
  (`prefer_passive_wait`), so a team thread whose teammates are late sleeps instead of taking
  their core; a team then slows about in proportion to the cores it lost instead of collapsing.

"Usable cores" are those this process may run on (`os.sched_getaffinity`: a container's or
`taskset`'s limit), not every core of the machine. An `OMP_NUM_THREADS` in the environment (as
`torchrun` sets) is kept, and an explicit thread count overrides both. The Python API changes
nothing by itself: call `apply_threads`, and set `OMP_WAIT_POLICY` before importing torch.
"""

from __future__ import annotations

import os

#: the kinds of work `default_threads` knows
KINDS = ("stream", "batch")

STREAM_MAX_THREADS = 4


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity; the machine's count where unknown)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def default_threads(kind: str, cores: int | None = None) -> int | None:
    """The default intra-op thread count for `kind` (see the module docstring).

    Args:
        kind: `stream` (batch-1 streaming) or `batch` (batched scoring and training).
        cores: Usable cores (default: `usable_cores()`).

    Returns: At least 1; None for PyTorch's own default.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}; got {kind!r}")
    if kind == "batch":
        return None
    cores = usable_cores() if cores is None else cores
    return max(1, min(STREAM_MAX_THREADS, cores // 2))


def prefer_passive_wait() -> None:
    """Make idle OpenMP threads sleep rather than spin, unless the environment says otherwise.

    It takes effect only before PyTorch is first imported (the OpenMP runtime reads it once).
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def apply_threads(threads: int | None, kind: str) -> int:
    """Set PyTorch's intra-op thread count: `threads` if given, else `OMP_NUM_THREADS` where the
    environment sets it, else `default_threads(kind)`. Returns the count now in effect."""
    import torch

    if threads is not None and threads < 1:
        raise ValueError(f"threads must be >= 1; got {threads}")
    if threads is None and "OMP_NUM_THREADS" not in os.environ:
        threads = default_threads(kind)
    if threads is not None:
        torch.set_num_threads(threads)
    return torch.get_num_threads()
