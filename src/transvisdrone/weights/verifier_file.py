"""Verifier files: safetensors whose metadata holds `format: transvisdrone-verifier` and the
`VerifierConfig` as JSON, checked as detector weights are (`safetensors_file`)."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import save_file

from ..config import from_dict
from ..errors import WeightsError, one_line, reading
from ..json_file import parse_json
from ..models.verifier import ClipVerifier, VerifierConfig
from .format import atomic_write, state_tensors
from .safetensors_file import check_shapes, load_tensors, meta_shapes, read_header
from .setup import InferenceSetup

FORMAT_NAME = "transvisdrone-verifier"


FORMAT_VERSION = "1"


#: The verifier shipped beside the default weights (`weights.format.SHIPPED_WEIGHTS`), trained on their detections.
SHIPPED_VERIFIER = Path(__file__).parents[1] / "assets" / "transvisdrone-n-t5-svanstrom-verifier.safetensors"



def save_verifier(model: ClipVerifier, path: str | Path, metadata: dict[str, str] | None = None) -> None:
    """Write the verifier's tensors (fp32) and config to a safetensors file, atomically; `metadata`
    (another verifier file's, say) cannot override the format or the model's own config."""
    tensors = state_tensors(model)
    meta = {**(metadata or {}), "format": FORMAT_NAME, "format_version": FORMAT_VERSION,
            "verifier_config": json.dumps(model.cfg.to_dict())}
    atomic_write(path, lambda tmp: save_file(tensors, tmp, metadata=meta))



def load_verifier(path: str | Path, map_location: str | torch.device = "cpu") -> ClipVerifier:
    """Rebuild a verifier from a file written by `save_verifier` (eval mode).

    Raises:
        WeightsError: Missing file, not a verifier file, or tensors that do not match its config.
    """
    with reading(path, WeightsError, "verifier file"):
        meta, shapes = read_header(path, "verifier file")
        if meta.get("format") != FORMAT_NAME:
            raise WeightsError(f"{path}: a safetensors file, but not a transvisdrone verifier "
                               f"(format {one_line(repr(meta.get('format')), 80)}; detector weights go to --weights)")
        try:
            cfg = from_dict(VerifierConfig, parse_json(meta["verifier_config"]))
        except Exception as err:  # noqa: BLE001 - config validation's boundary: say which entry is wrong
            raise WeightsError(f"{path}: invalid verifier_config metadata: {one_line(str(err))}") from None
        check_shapes(path, meta_shapes(lambda: ClipVerifier(cfg)), shapes)
        model = ClipVerifier(cfg)
        model.load_state_dict(load_tensors(path, map_location))
        return model.to(map_location).eval()



def copy_verifier(path: str | Path, out: str | Path, metadata: dict[str, str] | None = None,
                  power: float | None = None) -> VerifierConfig:
    """Copy the verifier file `path` to `out` (checked on loading), keeping its tensors and metadata and
    adding `metadata`; with `power`, that becomes its probability's exponent in the fused score
    (`inference.verify.fuse_scores`) and `power_set_from` records the old one. Returns the config of `path`.

    Raises:
        WeightsError: `path` is not a verifier file.
        ConfigError: `power` is outside the range `VerifierConfig` allows.
    """
    model = load_verifier(path)
    source = model.cfg
    meta = {**read_header(path, "verifier file")[0], **(metadata or {})}
    if power is not None:
        model.cfg = from_dict(VerifierConfig, {**source.to_dict(), "power": power})
        meta["power_set_from"] = f"{source.power:g}"
    save_verifier(model, out, meta)
    return source


def shipped_verifier() -> Path:
    """Path of the verifier shipped beside the default weights."""
    if not SHIPPED_VERIFIER.is_file():
        raise WeightsError(f"{SHIPPED_VERIFIER}: the shipped verifier is missing from this install; pass a file")
    return SHIPPED_VERIFIER


def chosen_verifier(weights: Path, setup: InferenceSetup, verifier: str | Path | bool | None) -> Path | None:
    """The verifier file `Detector.from_weights(weights, verifier=verifier)` loads, or None: `verifier`
    itself when it is a path, the one `setup` names beside `weights` when it is True (an error if that
    file is missing), none when it is False or None."""
    if verifier is None or verifier is False:
        return None
    if verifier is not True:
        return Path(verifier)
    if setup.verifier is None:
        return None
    named = weights.parent / setup.verifier
    if not named.is_file():
        raise WeightsError(f"{weights}: the verifier these weights name, {named}, is missing; pass "
                           f"verifier=False (--no-verifier) to run the detector alone")
    return named
