"""The last step of a recipe: the final weights and their verifier, written with their provenance.

The detector's tensors are copied unchanged; its metadata gains, as the shipped weights' metadata
has them (`tools/ship_weights.py`), `trained_on`, `recipe` and a `scores` line, here written from
the test-split `metrics.json` of `transvisdrone val`, plus `time_scale`, and an inference setup
naming the verifier copied beside it. The verifier keeps its tensors and metadata and gains
`trained_on`, `recipe` and `time_scale`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from safetensors.torch import save_file

from ..json_file import read_json
from ..metrics.report import format_value
from ..weights.format import atomic_write, inference_setup, load_weights, read_metadata
from ..weights.verifier_file import copy_verifier


def scores_line(metrics: dict) -> str:
    """One sentence of a `transvisdrone val` report (`metrics.json`): the split, frames and headline numbers."""
    settings = metrics.get("settings") or {}
    split, data, every = (settings.get(k, "?") for k in ("split", "data", "every"))
    ap50, coco, precision, recall, fppi = (format_value(metrics.get(k))
                                           for k in ("ap50", "ap50_coco", "precision", "recall", "fppi"))
    return (f"{split} split of {data} (1 frame in {every}: {metrics.get('frames')} frames, {metrics.get('targets')} "
            f"boxes): AP50 (11-point) {ap50}, COCO AP50 {coco}, P {precision} / R {recall} at best F1, "
            f"FPPI {fppi} at best F1")


def ship(weights: Path, verifier: Path, metrics: Path, out_dir: Path, name: str, provenance: dict[str, str]
         ) -> tuple[Path, Path]:
    """Write `out_dir/NAME.safetensors` (the detector `weights`) and `out_dir/NAME-verifier.safetensors`.

    Args:
        metrics: The final test-split `metrics.json`, for the `scores` line.
        provenance: `trained_on`, `verifier_trained_on`, `recipe` and `time_scale` texts.

    Returns:
        The paths of the two files written.
    """
    detector_out, verifier_out = out_dir / f"{name}.safetensors", out_dir / f"{name}-verifier.safetensors"
    _, tensors = load_weights(weights)
    setup = dataclasses.replace(inference_setup(weights), verifier=verifier_out.name)
    meta = {k: v for k, v in read_metadata(weights).items() if k not in ("img_size", "native_windows")}
    meta.update(trained_on=provenance["trained_on"], recipe=provenance["recipe"],
                time_scale=provenance["time_scale"], scores=scores_line(read_json(metrics, "metrics")),
                **setup.to_metadata())
    atomic_write(detector_out, lambda tmp: save_file(tensors, tmp, metadata=meta))
    copy_verifier(verifier, verifier_out, {"trained_on": provenance["verifier_trained_on"],
                                           "recipe": provenance["recipe"], "time_scale": provenance["time_scale"]})
    return detector_out, verifier_out
