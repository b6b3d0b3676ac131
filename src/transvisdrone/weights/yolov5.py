"""Import official YOLOv5 v6.0+/v7.0 checkpoints without the YOLOv5 code and without running pickled code.

The checkpoint is read by `weights.torch_checkpoint.read_torch_checkpoint` (never `torch.load`); the stubbed
`DetectionModel` tree is walked once (each module visited once) for its parameters and buffers, whose YOLOv5
layer indices (`model.17.cv1...`) are renamed to this package's module names (`neck.top_down3.cv1...`). Their
names and shapes are checked against the model the yaml describes before any tensor is copied.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from ..config import MAX_ANCHOR_VALUES, SCALES, ModelConfig
from ..errors import WeightsError, reading
from ..models import build_model
from .safe_unpickle import StubObject
from .safetensors_file import check_shapes, meta_shapes
from .torch_checkpoint import RepeatingView, read_torch_checkpoint

_BACKBONE = {0: "backbone.stem", 1: "backbone.stage2.0", 2: "backbone.stage2.1", 3: "backbone.stage3.0",
             4: "backbone.stage3.1", 5: "backbone.stage4.0", 6: "backbone.stage4.1", 7: "backbone.stage5.0",
             8: "backbone.stage5.1", 9: "backbone.stage5.2"}
#: YOLOv5 layer index -> module name, for the P3-P5 model (yolov5*.yaml) and the P2-P5 one (yolov5*-p2.yaml).
LAYER_NAMES = {
    3: {**_BACKBONE, 10: "neck.lateral5", 13: "neck.top_down4", 14: "neck.lateral4", 17: "neck.top_down3",
        18: "neck.down3", 20: "neck.bottom_up4", 21: "neck.down4", 23: "neck.bottom_up5", 24: "head"},
    4: {**_BACKBONE, 10: "neck.lateral5", 13: "neck.top_down4", 14: "neck.lateral4", 17: "neck.top_down3",
        18: "neck.lateral3", 21: "neck.top_down2", 22: "neck.down2", 24: "neck.bottom_up3", 25: "neck.down3",
        27: "neck.bottom_up4", 28: "neck.down4", 30: "neck.bottom_up5", 31: "head"},
}


def read_yolov5_checkpoint(path: str | Path) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """Return (model yaml dict + names + stride, flat YOLOv5 state dict) of a YOLOv5 `.pt` file."""
    path = Path(path)
    ckpt = read_torch_checkpoint(path, stubs=True)
    models = [ckpt.get(key) for key in ("ema", "model") if isinstance(ckpt, dict)]
    model = next((m for m in models if isinstance(m, StubObject)), None)
    if model is None:
        raise WeightsError(f"{path}: not a YOLOv5 checkpoint (expected a dict with a pickled 'model')")
    attrs = model.state if isinstance(model.state, dict) else {}
    if not isinstance(attrs.get("yaml"), dict) or "_modules" not in attrs:
        raise WeightsError(f"{path}: the pickled model has no YOLOv5 'yaml' description")
    state = _collect_tensors(model)
    info = dict(attrs["yaml"])
    info["names"] = attrs.get("names")
    return info, state


def _collect_tensors(root: StubObject) -> dict[str, torch.Tensor]:
    """Walk a stubbed nn.Module tree for what `state_dict()` holds (parameters, persistent buffers).

    Each module is visited once, under the first name that reaches it (a visited set), so a tree
    whose modules are shared under many names costs no more than its distinct modules.

    Raises:
        WeightsError: A module, parameter or buffer name that is not a string, or a parameter or buffer
            that repeats storage elements (`RepeatingView`).
    """
    out: dict[str, torch.Tensor] = {}
    visited: set[int] = set()
    stack = [(root, "")]
    while stack:
        obj, prefix = stack.pop()
        if id(obj) in visited:
            continue
        visited.add(id(obj))
        attrs = obj.state if isinstance(obj.state, dict) else {}
        skipped = attrs.get("_non_persistent_buffers_set") or set()
        for kind in ("_parameters", "_buffers", "_modules"):
            entries = attrs.get(kind) or {}
            if not isinstance(entries, dict) or not all(isinstance(name, str) for name in entries):
                raise WeightsError(f"the pickled model's {kind} are not a mapping of names")
            for name, value in entries.items():
                if isinstance(value, RepeatingView):
                    raise WeightsError(f"{prefix}{name[:80]} repeats elements of its storage (a stride of 0)")
                if kind == "_modules" and isinstance(value, StubObject):
                    stack.append((value, f"{prefix}{name}."))
                elif kind != "_modules" and isinstance(value, torch.Tensor) and name not in skipped:
                    out[prefix + name] = value
    return out


def yolov5_config(info: dict[str, Any], num_frames: int = 1) -> ModelConfig:
    """The `ModelConfig` equivalent to a YOLOv5 model yaml (v6.0+ layout only)."""
    first = (info.get("backbone") or [[None, None, None, []]])[0]
    if first[2] != "Conv" or list(first[3])[1:] != [6, 2, 2]:
        raise WeightsError(f"only YOLOv5 v6.0+ models (6x6 Conv stem) are supported; this one starts with "
                           f"{first[2]} {first[3]} (YOLOv5 <= v5.0 used a Focus stem)")
    depth, width = float(info["depth_multiple"]), float(info["width_multiple"])
    scale = next((k for k, v in SCALES.items() if v == (depth, width)), "s")
    names = info.get("names")
    nc = int(info["nc"])
    names = [str(n) for n in (names.values() if isinstance(names, dict) else names)] if names else None
    levels = len(info["head"][-1][0])
    if levels not in LAYER_NAMES:
        raise WeightsError(f"unsupported YOLOv5 head with {levels} detection levels")
    return ModelConfig(scale=scale, num_frames=num_frames, num_classes=nc,
                       names=names if names and len(names) == nc else None, p2=levels == 4,
                       anchors=None, depth_multiple=depth, width_multiple=width)


def rename_yolov5_state(state: dict[str, torch.Tensor], levels: int) -> dict[str, torch.Tensor]:
    """`model.<i>.<rest>` -> `<our module>.<rest>`, tensors as they are; YOLOv5's anchor buffers are dropped."""
    names = LAYER_NAMES[levels]
    out = {}
    for key, tensor in state.items():
        parts = key.split(".")
        if parts[0] != "model" or not parts[1].isdigit() or int(parts[1]) not in names:
            raise WeightsError(f"unexpected tensor {key!r} for a {levels}-level YOLOv5 v6.0+ model")
        if parts[-1] in ("anchors", "anchor_grid"):
            continue
        out[".".join([names[int(parts[1])], *parts[2:]])] = tensor
    return out


def yolov5_anchors(state: dict[str, torch.Tensor], info: dict[str, Any], strides: tuple[int, ...]) -> list:
    """Anchors in input pixels: the checkpoint's (possibly auto-anchored) buffer x stride, else the yaml's."""
    key = next((k for k in state if k.endswith(".anchors")), None)
    if key is None:
        return [[float(v) for v in level] for level in info["anchors"]]
    shape = tuple(state[key].shape)
    if len(shape) != 3 or shape[0] != len(strides) or shape[2] != 2 or not 1 <= shape[1] <= MAX_ANCHOR_VALUES // 2:
        raise WeightsError(f"{key} has shape {shape}, not ({len(strides)}, at most {MAX_ANCHOR_VALUES // 2}, 2)")
    grid_units = state[key].float().view(len(strides), -1, 2)
    return [(grid_units[i] * s).flatten().tolist() for i, s in enumerate(strides)]


def convert_yolov5(path: str | Path, num_frames: int = 1) -> tuple[ModelConfig, dict[str, torch.Tensor]]:
    """Read a YOLOv5 checkpoint into (config, state dict in this package's names).

    The tensors must be exactly those of the YOLOv5 model its yaml describes (checked on the meta
    device before anything is built); T > 1 adds temporal blocks that the file does not hold.
    """
    with reading(path, WeightsError, "YOLOv5 checkpoint (not a YOLOv5 v6.0+ model description)"):
        info, state = read_yolov5_checkpoint(path)
        cfg = yolov5_config(info, num_frames)
        cfg.anchors = [[round(v, 4) for v in level] for level in yolov5_anchors(state, info, cfg.strides)]
        single_frame = dataclasses.replace(cfg, num_frames=1)
        renamed = rename_yolov5_state(state, cfg.num_levels)  # views of the file's storages: nothing copied yet
        found = {k: tuple(v.shape) for k, v in renamed.items()}
        check_shapes(path, meta_shapes(lambda: build_model(single_frame)), found)
        return cfg, {k: v.float() if v.is_floating_point() else v for k, v in renamed.items()}
