"""The streaming engine's onnxruntime backend: the exported frame and temporal parts (`export`) run by
onnxruntime, on the CPU or its CUDA provider (the ring buffer and the rest: `export.parts_backend`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..errors import ConfigError
from .parts_backend import ExportedPartsBackend


class OnnxStreamBackend(ExportedPartsBackend):
    """Frame part + temporal part of an ONNX export on onnxruntime, as a `StreamBackend`.

    Args:
        manifest: The export's `.onnx.json` (or its folder).
        device: `cpu`, or `cuda` / `cuda:N` for onnxruntime's CUDA provider (where installed).
        stride: Frame step inside a clip.
        threads: onnxruntime's intra-op threads; None for PyTorch's count (`torch.get_num_threads()`,
            which `threads.apply_threads` and the commands' `--threads` set).
        tiles: Run the export's parts for tiles of this shape (`WxH`) instead of the whole frame's.

    Attributes: those of `ExportedPartsBackend` (`input_size`, `verifier_file`, ...).
    """

    def __init__(self, manifest: str | Path, device: str = "cpu", stride: int = 1, threads: int | None = None,
                 tiles: str | None = None) -> None:
        try:
            import onnxruntime as ort
        except ImportError:
            raise ConfigError("--backend onnxruntime needs onnxruntime: pip install 'transvisdrone[export]'") from None

        super().__init__(manifest, stride, tiles)
        providers = ["CPUExecutionProvider"]
        if device.startswith("cuda"):
            if "CUDAExecutionProvider" not in ort.get_available_providers():
                raise ConfigError("--device cuda with --backend onnxruntime needs onnxruntime-gpu")
            index = int(device.split(":")[1]) if ":" in device else 0
            providers.insert(0, ("CUDAExecutionProvider", {"device_id": index}))
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads or torch.get_num_threads()
        self.frame = ort.InferenceSession(str(self.files["frame"]), options, providers=providers)
        self.temporal = ort.InferenceSession(str(self.files["temporal"]), options, providers=providers)

    def run_frame(self, frames: np.ndarray) -> list[np.ndarray]:
        return self.frame.run(None, {"frames": frames})

    def run_temporal(self, feed: dict[str, np.ndarray]) -> list[np.ndarray]:
        return self.temporal.run(None, feed)
