"""Model weights as safetensors files that carry their `ModelConfig`, and partial loading by name/shape."""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import torch
from safetensors.torch import save_file

from ..config import ModelConfig
from ..errors import WeightsError, one_line, reading
from ..models import TransVisDrone, build_model
from .safetensors_file import check_shapes, load_tensors, meta_shapes, read_header
from .setup import InferenceSetup

FORMAT_NAME = "transvisdrone-weights"
FORMAT_VERSION = "1"

#: The detector shipped inside the package, trained on real video (see the README: what on).
SHIPPED_WEIGHTS = Path(__file__).parents[1] / "assets" / "transvisdrone-n-t5-svanstrom.safetensors"


def _packaged(path: Path) -> Path:
    if not path.is_file():
        raise WeightsError(f"{path}: the shipped weights are missing from this install; pass a weights file")
    return path


def shipped_weights() -> Path:
    """Path of the default weights shipped with the package (trained on real drone video)."""
    return _packaged(SHIPPED_WEIGHTS)


def weights_or_shipped(path: str | Path | None) -> Path:
    """`path`, or the shipped weights when it is None (the CLI's `--weights` left out)."""
    return Path(path) if path is not None else shipped_weights()


def inference_setup(path: str | Path) -> InferenceSetup:
    """The `InferenceSetup` a weights file carries: its input size, native-resolution flag and verifier."""
    with reading(path, WeightsError, "weights file"):
        return InferenceSetup.from_metadata(read_metadata(path))


def atomic_write(path: str | Path, write: Callable[[str], None]) -> None:
    """Call `write(tmp_path)` then rename the temp file onto `path`, so a crash never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def state_tensors(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """`module`'s parameters and buffers as contiguous CPU tensors, floating-point ones as fp32 (for safetensors)."""
    return {k: v.detach().float().contiguous().cpu() if v.is_floating_point() else v.detach().contiguous().cpu()
            for k, v in module.state_dict().items()}


def save_weights(model: TransVisDrone, path: str | Path, metadata: dict[str, str] | None = None) -> None:
    """Write `model`'s parameters and buffers (fp32) plus its config to a safetensors file, atomically."""
    tensors = state_tensors(model)
    meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "model_config": model.cfg.to_json()}
    meta.update(metadata or {})
    atomic_write(path, lambda tmp: save_file(tensors, tmp, metadata=meta))


def read_metadata(path: str | Path) -> dict[str, str]:
    """The metadata of a transvisdrone weights file, with a clear error for anything else."""
    return _read_weights_header(path)[0]


def _read_weights_header(path: str | Path) -> tuple[dict[str, str], dict[str, tuple[int, ...]]]:
    meta, shapes = read_header(path, "weights file")
    if meta.get("format") != FORMAT_NAME or "model_config" not in meta:
        raise WeightsError(f"{path}: a safetensors file, but not transvisdrone weights (no model_config metadata)")
    return meta, shapes


def load_weights(path: str | Path, map_location: str | torch.device = "cpu") -> tuple[ModelConfig, dict]:
    """Read (config, state_dict) from a weights file written by `save_weights`.

    The config is validated and its tensor shapes compared with the file's before any tensor is read.
    """
    with reading(path, WeightsError, "weights file"):
        meta, shapes = _read_weights_header(path)
        InferenceSetup.from_metadata(meta)
        cfg = _config_of(path, meta)
        check_shapes(path, meta_shapes(lambda: build_model(cfg)), shapes)
        return cfg, load_tensors(path, map_location)


def model_config(path: str | Path) -> ModelConfig:
    """The validated `ModelConfig` a weights file carries, read from its header alone."""
    with reading(path, WeightsError, "weights file"):
        return _config_of(path, read_metadata(path))


def _config_of(path: str | Path, meta: dict[str, str]) -> ModelConfig:
    """The validated config of `meta`; any failure is a WeightsError that says the config is invalid."""
    try:
        return ModelConfig.from_json(meta["model_config"])
    except Exception as err:  # noqa: BLE001 - config validation's boundary: say which entry is wrong
        raise WeightsError(f"{path}: invalid model_config metadata: {one_line(str(err))}") from None


def model_from_weights(path: str | Path, map_location: str | torch.device = "cpu") -> TransVisDrone:
    """Rebuild the model described by a weights file and load its tensors (strict)."""
    cfg, state = load_weights(path, map_location)
    model = build_model(cfg)
    model.load_state_dict(state)
    return model


def load_matching(model: TransVisDrone, state: dict[str, torch.Tensor], source: str = "weights") -> dict[str, int]:
    """Copy tensors of `state` into `model` where name and shape agree (e.g. YOLOv5 into a T > 1 model).

    Temporal blocks absent from `state` keep their fresh initialisation. Where only the number of
    classes differs, the head's box and objectness outputs are copied and its class outputs stay
    freshly initialised, with a warning.

    Returns:
        Counts of tensors `loaded`, `partial` (head, class-count mismatch) and `skipped`.
    """
    own = model.state_dict()
    counts = {"loaded": 0, "partial": 0, "skipped": 0}
    with torch.no_grad():
        for name, target in own.items():
            value = state.get(name)
            if value is not None and value.shape == target.shape:
                target.copy_(value)
                counts["loaded"] += 1
            elif value is not None and name.startswith("head.m.") and value.shape[1:] == target.shape[1:]:
                _copy_box_outputs(target, value, model.head.num_anchors)
                counts["partial"] += 1
            else:
                counts["skipped"] += 1
    if counts["partial"]:
        warnings.warn(f"{source}: class count differs from the model's {model.cfg.num_classes}; head class "
                      f"outputs re-initialised, box and objectness outputs loaded", stacklevel=2)
    return counts


def _copy_box_outputs(target: torch.Tensor, value: torch.Tensor, num_anchors: int) -> None:
    """Copy the first 5 outputs (x, y, w, h, obj) per anchor of a head conv with another class count."""
    t = target.view(num_anchors, -1, *target.shape[1:])
    v = value.view(num_anchors, -1, *value.shape[1:])
    t[:, :5] = v[:, :5]
