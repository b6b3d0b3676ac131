"""The streaming engine's OpenVINO backend: the same ONNX export (`export`) run by OpenVINO's CPU plugin.

OpenVINO reads the export's frame and temporal graphs as they are (no conversion step, no files of its own);
the ring buffer, decoding and the verifier are those of every export backend (`export.parts_backend`). The
graphs are compiled with f32 inference precision: on CPUs with bf16 units OpenVINO would otherwise run them in
bf16, and the detections would no longer be PyTorch's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..errors import ConfigError
from .parts_backend import ExportedPartsBackend


class OpenVinoStreamBackend(ExportedPartsBackend):
    """Frame part + temporal part of an ONNX export on OpenVINO (CPU), as a `StreamBackend`.

    Args:
        manifest: The export's `.onnx.json` (or its folder).
        device: `cpu` (the only device this backend runs on).
        stride: Frame step inside a clip.
        threads: OpenVINO's inference threads; None for PyTorch's count (`torch.get_num_threads()`,
            which `threads.apply_threads` and the commands' `--threads` set).
        tiles: Run the export's parts for tiles of this shape (`WxH`) instead of the whole frame's.

    Attributes: those of `ExportedPartsBackend` (`input_size`, `verifier_file`, ...).
    """

    def __init__(self, manifest: str | Path, device: str = "cpu", stride: int = 1, threads: int | None = None,
                 tiles: str | None = None) -> None:
        try:
            import openvino as ov
        except ImportError:
            raise ConfigError("--backend openvino needs openvino: pip install 'transvisdrone[openvino]'") from None
        if device != "cpu":
            raise ConfigError(f"--backend openvino runs on the CPU; --device {device} needs --backend torch or "
                              f"onnxruntime")

        super().__init__(manifest, stride, tiles)
        core = ov.Core()
        config = {"INFERENCE_NUM_THREADS": threads or torch.get_num_threads(), "INFERENCE_PRECISION_HINT": "f32",
                  "PERFORMANCE_HINT": "LATENCY"}
        self.frame = core.compile_model(core.read_model(str(self.files["frame"])), "CPU", config)
        self.temporal = core.compile_model(core.read_model(str(self.files["temporal"])), "CPU", config)

    def run_frame(self, frames: np.ndarray) -> list[np.ndarray]:
        return list(self.frame({"frames": frames}).to_tuple())

    def run_temporal(self, feed: dict[str, np.ndarray]) -> list[np.ndarray]:
        return list(self.temporal(feed).to_tuple())
