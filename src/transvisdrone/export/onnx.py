"""ONNX export: the clip model and, for streaming, its two parts, each checked with onnxruntime.

Files written to the output folder, for a model named NAME:

- `NAME.clip.onnx`: clips Tensor[B, T, 3, H, W] -> per level raw Tensor[B, T, A, H_l, W_l, K] (the
  head's layout, `TransVisDrone.forward`: A = 3 anchors and K = 5 + C for YOLOv5's head, A = 1 and
  K = 4 * DFL_BINS + C for the anchor-free one).
- `NAME.frame.onnx`: backbone + neck, frames Tensor[N, 3, H, W] -> per level features
  Tensor[N, C_l, H_l, W_l].
- `NAME.temporal.onnx`: temporal blocks + head for the newest frame, per level the features of
  the last T frames Tensor[B, T, C_l, H_l, W_l] (oldest first) -> per level raw
  Tensor[B, A, H_l, W_l, K].
- `NAME.tilesWxH.frame.onnx`, `NAME.tilesWxH.temporal.onnx`: the two streaming parts again for the input of
  W x H tiles, batch dynamic (one stream per tile), for each tile shape that a weights' scale (or an asked
  one) cuts the export's frames into (`inference.tiles.plan_tiles`); none without a frame size.
- `NAME.onnx.json`: the manifest the export backends read (`export.parts_backend`; model config, input
  size, dtype, file and tensor names, the errors measured at export, the verifier, the weights' scales and
  the tile parts by tile shape).
- The verifier the weights name (`verifier`), copied beside the graphs: it runs in PyTorch.

The input size is fixed (window padding and the attention masks depend on it); the batch is
dynamic with `dynamic_batch`. PyTorch letterboxes a frame to the smallest multiple of the stride
around it (a 640x512 frame at 320 px: 320x256), and the detector is not invariant to the padding
(a 320x320 input adds 32 grey rows above and below the frame, which the convolutions and attention
windows see), so an export gives PyTorch's detections only for frames whose letterbox is its input:
`frame_size` exports the input of frames of that size, the default a square `img_size` input.
Each graph is run with onnxruntime on random input and compared with PyTorch in fp32: to 1e-4
(absolute and relative) for fp32 graphs, to 2e-2 for fp16 ones.
"""

from __future__ import annotations

import copy
import json
import shutil
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..data.letterbox import letterbox_params
from ..errors import TransVisDroneError
from ..inference.tiles import plan_tiles
from ..models import TransVisDrone
from ..models.newest_frame import newest_frame_block, plan_block

FORMAT = "transvisdrone-onnx"
TOLERANCE = {"float32": 1e-4, "float16": 2e-2}


class ExportError(TransVisDroneError):
    """Exporting failed, or an exported graph disagrees with PyTorch."""


class FramePart(nn.Module):
    """Backbone + neck of independent frames."""

    def __init__(self, model: TransVisDrone) -> None:
        super().__init__()
        self.model = model

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(self.model.extract(frames))


class TemporalPart(nn.Module):
    """Temporal blocks + head for the newest frame of T cached feature sets (`stream_temporal`).

    Args:
        model: The detector.
        sizes: Per level the feature map's (H, W): the window gathers and attention biases are
            made here, so that the graph holds them as constants.
    """

    def __init__(self, model: TransVisDrone, sizes: list[tuple[int, int]]) -> None:
        super().__init__()
        self.model = model
        param = next(model.parameters())
        with torch.no_grad():
            self.plans = [plan_block(block, h, w, param.device, param.dtype)
                          for block, (h, w) in zip(model.temporal or [], sizes, strict=False)]

    def forward(self, *feats: torch.Tensor) -> tuple[torch.Tensor, ...]:
        if self.model.temporal is None:
            newest = [x[:, -1] for x in feats]
        else:
            newest = [newest_frame_block(block, x, plan)
                      for block, x, plan in zip(self.model.temporal, feats, self.plans, strict=True)]
        return tuple(self.model.head(newest))


class ClipPart(nn.Module):
    """The clip model, outputs as a tuple."""

    def __init__(self, model: TransVisDrone) -> None:
        super().__init__()
        self.model = model

    def forward(self, clips: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(self.model(clips))


def _part(name: str, model: TransVisDrone, sizes: list[tuple[int, int]]) -> nn.Module:
    if name == "temporal":
        return TemporalPart(model, sizes)
    return ClipPart(model) if name == "clip" else FramePart(model)


def _parts(clips: torch.Tensor, feats: list[torch.Tensor], levels: list[str],
           raw: list[str]) -> dict[str, tuple[list[str], list[str], tuple[torch.Tensor, ...]]]:
    """Per part: (input names, output names, example inputs)."""
    return {"clip": (["clips"], [f"clip_{r}" for r in raw], (clips,)),
            "frame": (["frames"], [f"features{i}" for i in range(len(levels))], (clips[:, -1],)),
            "temporal": (levels, raw, tuple(feats))}


def _export(module: nn.Module, args: tuple[torch.Tensor, ...], path: Path, inputs: list[str], outputs: list[str],
            dynamic_batch: bool, opset: int) -> None:
    axes = {name: {0: "batch"} for name in inputs + outputs} if dynamic_batch else None
    with warnings.catch_warnings(), torch.no_grad():
        # the TorchScript-based exporter: shapes are static here, its warnings say so
        warnings.simplefilter("ignore")
        torch.onnx.export(module, args, str(path), dynamo=False, opset_version=opset, input_names=inputs,
                          output_names=outputs, dynamic_axes=axes, do_constant_folding=True)


def _write_parts(model: TransVisDrone, out_dir: Path, stem: str, input_size: tuple[int, int], parts: tuple[str, ...],
                 half: bool, dynamic_batch: bool, opset: int) -> dict:
    """Export and check `parts` (of clip, frame, temporal) for one input (height, width) as `<stem>.<part>.onnx`.

    Returns:
        The manifest's entries for them: `files` and `max_abs_error` by part, `input_size`, `feature_shapes`
        (per level [C_l, H_l, W_l]).
    """
    dtype = torch.float16 if half else torch.float32
    t, batch = model.num_frames, 2 if dynamic_batch else 1
    levels = [f"level{i}" for i in range(len(model.strides))]
    raw = [f"raw{i}" for i in range(len(model.strides))]
    gen = torch.Generator().manual_seed(0)
    clips = torch.rand(batch, t, 3, *input_size, generator=gen)
    with torch.no_grad():  # inference-mode tensors cannot be traced
        feats = [f.view(batch, t, *f.shape[1:]) for f in model.extract(clips.flatten(0, 1))]
    exported = copy.deepcopy(model).to(dtype)
    sizes = [tuple(f.shape[-2:]) for f in feats]
    files, errors = {}, {}
    for part, (inputs, outputs, args) in _parts(clips, feats, levels, raw).items():
        if part not in parts:
            continue
        path = out_dir / f"{stem}.{part}.onnx"
        _export(_part(part, exported, sizes), tuple(a.to(dtype) for a in args), path, inputs, outputs,
                dynamic_batch, opset)
        errors[part] = _check(path, _part(part, model, sizes), args, inputs, "float16" if half else "float32")
        files[part] = path.name
    return {"files": files, "input_size": list(input_size), "feature_shapes": [list(f.shape[2:]) for f in feats],
            "max_abs_error": errors}


def tile_key(shape: tuple[int, int]) -> str:
    """`WxH` of a (height, width) tile shape: the key of its parts in a manifest's `tiles`."""
    return f"{shape[1]}x{shape[0]}"


def tile_shapes(frame_size: tuple[int, int], scales: Sequence[float], img_size: int) -> list[tuple[int, int]]:
    """The distinct (height, width) tile shapes that (H, W) frames are cut into at `scales` with `img_size` tiles
    (`inference.tiles.plan_tiles`; a scale at which the frames fit one tile adds none)."""
    grids = [plan_tiles(frame_size, scale, img_size) for scale in scales]
    return sorted({grid.tile_shape for grid in grids if grid.tiled})


def _check(path: Path, module: nn.Module, args: tuple[torch.Tensor, ...], inputs: list[str], dtype: str) -> float:
    """Max abs error of onnxruntime against (fp32) PyTorch `module`, raising `ExportError` beyond the tolerance."""
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feed = {name: a.cpu().numpy().astype(dtype) for name, a in zip(inputs, args, strict=True)}
    got = session.run(None, feed)
    with torch.no_grad():
        ref = module(*args)
    tol, worst = TOLERANCE[dtype], 0.0
    for name, g, r in zip([o.name for o in session.get_outputs()], got, ref, strict=True):
        r = r.cpu().numpy()
        err = float(np.abs(g.astype(np.float32) - r).max())
        worst = max(worst, err)
        if not np.allclose(g.astype(np.float32), r, rtol=tol, atol=tol):
            raise ExportError(f"{path}: output {name} differs from PyTorch by up to {err:.3g} (tolerance {tol})")
    return worst


def export_input_size(img_size: int, stride: int, frame_size: tuple[int, int] | None = None) -> tuple[int, int]:
    """The (height, width) network input of an export: PyTorch's letterbox of `frame_size` (h, w) frames
    at `img_size` on the longer side, or `img_size` x `img_size` without a frame size."""
    if frame_size is None:
        return img_size, img_size
    return letterbox_params(frame_size, img_size, stride, square=False).input_size


def export_onnx(model: TransVisDrone, out_dir: str | Path, name: str = "model", img_size: int = 640,
                half: bool = False, dynamic_batch: bool = False, opset: int = 17,
                frame_size: tuple[int, int] | None = None, verifier: Path | None = None,
                scales: dict[str, float] | None = None, tile_scales: Sequence[float] = ()) -> Path:
    """Write the clip model and the two streaming parts as ONNX, checked against PyTorch, and tile parts.

    Args:
        model: The detector (CPU; put in eval mode).
        out_dir: Output folder (created).
        name: File name stem.
        img_size: Longer side of the network input, a multiple of the coarsest stride (e.g. 640); also the
            side of a tile.
        half: Export fp16 graphs (for GPUs / TensorRT); checked against fp32 PyTorch.
        dynamic_batch: Make the batch dimension dynamic (several streams per call).
        opset: ONNX opset.
        frame_size: (height, width) of the frames the export will run: its input is then the letterbox
            PyTorch gives them (`export_input_size`); None: a square `img_size` input.
        verifier: A verifier file to copy beside the graphs and name in the manifest (None: none).
        scales: The weights' pixel scale per kind of camera (`InferenceSetup.scales`), recorded in the
            manifest for `--tile-scale auto`; None: none recorded (frames run whole).
        tile_scales: More scales to write tile parts for, beside those of `scales`.

    Returns:
        The manifest path `<out_dir>/<name>.onnx.json`.

    Raises:
        ExportError: onnx/onnxruntime missing, or a graph disagrees with PyTorch.
    """
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError as err:
        raise ExportError(f"ONNX export needs onnx and onnxruntime: pip install 'transvisdrone[export]' ({err})") \
            from None
    stride = max(model.strides)
    if img_size % stride:
        raise ExportError(f"--img must be a multiple of {stride}, got {img_size}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = copy.deepcopy(model).cpu().float().eval()
    whole = _write_parts(model, out_dir, name, export_input_size(img_size, stride, frame_size),
                         ("clip", "frame", "temporal"), half, dynamic_batch, opset)
    shapes = [] if frame_size is None else tile_shapes(frame_size, [*(scales or {}).values(), *tile_scales], img_size)
    tiles = {tile_key(shape): _write_parts(model, out_dir, f"{name}.tiles{tile_key(shape)}",
                                           export_input_size(img_size, stride, shape), ("frame", "temporal"), half,
                                           True, opset)
             for shape in shapes}
    if verifier is not None and (out_dir / verifier.name).resolve() != Path(verifier).resolve():
        shutil.copyfile(verifier, out_dir / verifier.name)
    levels = [f"level{i}" for i in range(len(model.strides))]
    manifest = {"format": FORMAT, "version": 2, "model_config": model.cfg.to_dict(), **whole, "img_size": img_size,
                "frame_size": None if frame_size is None else list(frame_size),
                "verifier": None if verifier is None else verifier.name, "dtype": "float16" if half else "float32",
                "dynamic_batch": dynamic_batch, "inputs": {"clip": "clips", "frame": "frames", "temporal": levels},
                "scales": scales, "tiles": tiles}
    path = out_dir / f"{name}.onnx.json"
    path.write_text(json.dumps(manifest, indent=2))
    return path
