"""The OpenVINO backend streams the ONNX export like the PyTorch engine (raw outputs, several streams) and refuses
devices other than the CPU. Detections through `detect`: `test_backend_parity`; without openvino:
`commands/test_optional_extras`."""

import numpy as np
import pytest
import torch
from test_export import raw_steps, tiny_model  # skips this module without onnxruntime, as the export needs it

from transvisdrone.errors import ConfigError
from transvisdrone.export.onnx import export_onnx
from transvisdrone.export.openvino_backend import OpenVinoStreamBackend
from transvisdrone.stream.engine import StreamingDetector


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    pytest.importorskip("openvino")
    model = tiny_model()
    return model, export_onnx(model, tmp_path_factory.mktemp("onnx"), name="tiny", img_size=64, dynamic_batch=True)


def test_openvino_backend_streams_like_pytorch_for_several_streams(exported):
    model, manifest = exported
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(5)]
    ref = raw_steps(StreamingDetector.from_model(model, img_size=64, square=True), frames)
    got = raw_steps(StreamingDetector(OpenVinoStreamBackend(manifest, threads=1), num_streams=2), frames, streams=2)
    for g_step, r_step in zip(got, ref, strict=True):
        for g, r in zip(g_step, r_step, strict=True):
            torch.testing.assert_close(g, r.expand_as(g), atol=1e-4, rtol=1e-4)
    # the outputs of one step are not overwritten by the next (they are copies, not the runtime's buffers)
    assert max(float((a - b).abs().max()) for a, b in zip(got[4], got[0], strict=True)) > 1e-3


def test_openvino_backend_runs_on_the_cpu_only(exported):
    with pytest.raises(ConfigError, match="--backend openvino runs on the CPU; --device cuda"):
        OpenVinoStreamBackend(exported[1], device="cuda")

