"""The part of a command's summary line that says how the detector ran: backend, input size, verifier."""

from __future__ import annotations

from pathlib import Path


def run_settings(backend: str, img_size: int | None, verifier: Path | None,
                 input_size: tuple[int, int] | None = None, tiling: str | None = None) -> str:
    """`backend torch, input 320x256 (320 px), verifier V.safetensors`.

    Args:
        backend: `torch`, `onnxruntime` or `openvino`.
        img_size: Longer side of the network input; None: each frame at its own size.
        verifier: The verifier file that rescored the detections, or None (the detector alone).
        input_size: The (height, width) network input the frames ran at, where one is known.
        tiling: How frames were tiled (`stream.tiled.TiledStreamingDetector.tiling`), None: not tiled.
    """
    scale = f"{img_size} px" if img_size is not None else "each frame at its own size"
    size = f"input {input_size[1]}x{input_size[0]} ({scale})" if input_size is not None else f"input {scale}"
    checked = f"verifier {verifier.name}" if verifier is not None else "no verifier"
    return f"backend {backend}, {size}, {tiling or 'no tiling'}, {checked}"
