"""The uniform average of several weights files of one architecture (a "model soup", Wortsman et al.,
ICML 2022): fine-tunes that share a start average into one model that is often better than each
of them, at no cost at inference time.

Every floating-point tensor (parameters and the BatchNorm running statistics) is the mean of the
files' tensors; integer buffers (BatchNorm's batch counters) are taken from the first file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import torch
from safetensors.torch import save_file

from ..errors import WeightsError
from .format import atomic_write, inference_setup, load_weights, model_config, read_metadata

#: metadata that describes the averaged model as well as each ingredient; the rest (epoch,
#: provenance, validation numbers) belongs to one ingredient and is dropped
KEPT_METADATA = ("format", "format_version", "model_config")


def average_state_dicts(states: Sequence[dict[str, torch.Tensor]], names: Sequence[str]) -> dict[str, torch.Tensor]:
    """The mean of `states` (same keys and shapes), float tensors in float64 then fp32.

    `names` label the states in errors (one per state)."""
    first, first_name = states[0], names[0]
    for state, name in zip(states[1:], names[1:], strict=True):
        if state.keys() != first.keys():
            extra = sorted(state.keys() - first.keys())[:3] or sorted(first.keys() - state.keys())[:3]
            raise WeightsError(f"{name}: its tensors differ from those of {first_name} (e.g. {extra})")
        for key, value in state.items():
            if value.shape != first[key].shape:
                raise WeightsError(f"{name}: tensor {key} has shape {tuple(value.shape)}, "
                                   f"{first_name} has {tuple(first[key].shape)}")
    averaged = {}
    for key, value in first.items():
        if value.is_floating_point():
            total = sum(state[key].double() for state in states)
            averaged[key] = (total / len(states)).float().contiguous()
        else:
            averaged[key] = value.contiguous()
    return averaged


def average_weights(paths: Sequence[str | Path], out: str | Path) -> dict[str, str]:
    """Write the uniform average of the weights files `paths` (at least two, one model config and
    input size) to `out`, atomically; returns the written metadata (`averaged_from` lists the files).

    Model configs are compared as configs, not as their stored text, so files written before an
    option existed average with files that store its default. The soup names the ingredients'
    verifier when they all name the same one, else none (a fine-tune of the shipped weights names
    none: give the verifier with `--verifier` where it is run)."""
    paths = [Path(p) for p in paths]
    if len(paths) < 2:
        raise WeightsError(f"averaging needs at least two weights files, got {len(paths)}")
    metas = [read_metadata(p) for p in paths]
    configs = [model_config(p) for p in paths]
    setups = [inference_setup(p) for p in paths]
    for path, cfg, setup in zip(paths[1:], configs[1:], setups[1:], strict=True):
        if cfg != configs[0] or replace(setup, verifier=None) != replace(setups[0], verifier=None):
            what = "model config" if cfg != configs[0] else "inference setup"
            raise WeightsError(f"{path}: its {what} differs from that of {paths[0]}; only weights of one "
                               "architecture, input size and training scale can be averaged")
    states = [load_weights(p)[1] for p in paths]
    tensors = average_state_dicts(states, [str(p) for p in paths])
    verifiers = {setup.verifier for setup in setups}
    setup = replace(setups[0], verifier=verifiers.pop() if len(verifiers) == 1 else None)
    meta = {**{k: metas[0][k] for k in KEPT_METADATA}, **setup.to_metadata()}
    meta["averaged_from"] = ", ".join(str(p) for p in paths)
    atomic_write(out, lambda tmp: save_file(tensors, tmp, metadata=meta))
    return meta
