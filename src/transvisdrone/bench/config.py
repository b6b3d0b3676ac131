"""What the throughput benchmark measures: the names of its modes (`bench_modes` builds them) and
`BenchConfig`. Light to import, so that the command line lists the modes without loading PyTorch."""

from __future__ import annotations

from dataclasses import dataclass

MODES = ("yolov5", "naive_sliding", "naive_sliding_kernels", "streaming", "streaming_uncached", "streaming_causal",
         "streaming_causal_cached", "non_overlapping", "non_overlapping_kernels", "onnxruntime",
         "openvino")


@dataclass
class BenchConfig:
    """What to measure. `frames` per repeat is rounded up to a multiple of T."""

    scale: str = "s"
    num_frames: int = 5
    img_size: int = 640
    batch: int = 1
    device: str = "cpu"
    half: bool = False
    repeats: int = 5
    frames: int = 10
    warmup: int = 5
    temporal_dim: int | None = None
    modes: tuple[str, ...] = MODES
    seed: int = 0
    width_multiple: float | None = None  # overrides the scale's width (small test models)
    threads: int | None = None  # CPU threads for PyTorch, onnxruntime and OpenVINO; None keeps PyTorch's default
    weights: str | None = None  # time this weights file (its scale and T replace `scale`, `num_frames`)
