"""Every inference path still gives the numbers recorded in `golden/outputs.json` (see `golden_outputs`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from golden_outputs import GOLDEN, compute_golden


def _compare(name: str, got: object, want: object) -> list[str]:
    if isinstance(want, dict) and "scores" in want:
        if len(got["scores"]) != len(want["scores"]) or got["classes"] != want["classes"]:
            return [f"{name}: {len(got['scores'])} detections of classes {got['classes']}, recorded "
                    f"{len(want['scores'])} of {want['classes']}"]
        boxes_ok = np.allclose(got["boxes_xyxy"], want["boxes_xyxy"], atol=0.05) if want["scores"] else True
        scores_ok = np.allclose(got["scores"], want["scores"], atol=1e-4)
        return [] if boxes_ok and scores_ok else [f"{name}: boxes or scores moved: {got} != {want}"]
    if isinstance(want, dict):
        return [f"{name}.{key}: {got[key]} != {value}" for key, value in want.items()
                if not np.isclose(got[key], value, atol=1e-6)]
    if len(got) != len(want):
        return [f"{name}: {len(got)} frames, recorded {len(want)}"]
    return [problem for i, (g, w) in enumerate(zip(got, want, strict=True))
            for problem in _compare(f"{name}[{i}]", g, w)]


def test_every_path_gives_the_recorded_outputs(shared_data, tmp_path):
    if not (shared_data / "svanstrom").is_dir():
        pytest.skip("the real videos of ../shared/data are absent")
    recorded = json.loads(GOLDEN.read_text())
    outputs = compute_golden(shared_data, tmp_path)
    assert sorted(outputs) == sorted(recorded)
    problems = [p for name in recorded for p in _compare(name, outputs[name], recorded[name])]
    problems += _compare("onnxruntime against PyTorch", outputs["detect_onnxruntime"], outputs["detect"])
    assert not problems, "\n".join(problems[:10])
