"""ONNX export: graphs agree with PyTorch, and the onnxruntime backend streams like the PyTorch engine."""

import json

import numpy as np
import pytest
import torch

from transvisdrone.api import Detector
from transvisdrone.cli import main
from transvisdrone.config import ModelConfig, TemporalConfig
from transvisdrone.data.letterbox import letterbox_params
from transvisdrone.export.onnx import ExportError, export_onnx
from transvisdrone.inference.clip_runner import frame_to_tensor
from transvisdrone.models import build_model
from transvisdrone.stream.engine import StreamingDetector

pytest.importorskip("onnxruntime")
onnx = pytest.importorskip("onnx")


def tiny_model(causal: bool = False):
    torch.manual_seed(0)
    cfg = ModelConfig.preset("n", num_frames=3, width_multiple=0.125, temporal=TemporalConfig(causal=causal))
    model = build_model(cfg).eval()
    with torch.no_grad():  # make the temporal blocks matter (fresh ones are nearly the identity)
        for block in model.temporal:
            for layer in block.layers:
                layer.attn.relative_position_bias_table.normal_(0, 2.0)
                layer.attn.qkv.weight.mul_(4)
    return model


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    model = tiny_model()
    out = tmp_path_factory.mktemp("onnx")
    return model, export_onnx(model, out, name="tiny", img_size=64, dynamic_batch=True)


def raw_steps(engine, frames, streams: int = 1):
    box = letterbox_params(frames[0].shape[:2], 64, 32, square=True)
    outs = []
    engine.reset()
    with torch.inference_mode():
        for i, frame in enumerate(frames):
            x = frame_to_tensor(frame, box)[None].expand(streams, -1, -1, -1).contiguous()
            feats = engine.backend.mix(engine.backend.extract(x), torch.tensor([i == 0] * streams))
            outs.append(engine.backend.head(feats))
    return outs


def test_manifest_lists_three_checked_graphs(exported):
    _, manifest = exported
    info = json.loads(manifest.read_text())
    assert set(info["files"]) == {"clip", "frame", "temporal"}
    for part, file in info["files"].items():
        onnx.checker.check_model(str(manifest.parent / file))
        assert info["max_abs_error"][part] < 1e-4
    assert info["input_size"] == [64, 64] and info["dtype"] == "float32"


def test_onnxruntime_backend_streams_like_pytorch_for_several_streams(exported):
    from transvisdrone.export.onnx_backend import OnnxStreamBackend

    model, manifest = exported
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(5)]
    ref = raw_steps(StreamingDetector.from_model(model, img_size=64, square=True), frames)
    got = raw_steps(StreamingDetector(OnnxStreamBackend(manifest), num_streams=2), frames, streams=2)
    for g_step, r_step in zip(got, ref, strict=True):
        for g, r in zip(g_step, r_step, strict=True):
            torch.testing.assert_close(g, r.expand_as(g), atol=1e-4, rtol=1e-4)
    # the temporal part saw the clip: a frame's output differs from the first frame's
    assert max(float((a - b).abs().max()) for a, b in zip(ref[4], ref[0], strict=True)) > 1e-3


def test_an_export_for_a_frame_size_takes_the_letterbox_pytorch_gives_those_frames():
    from transvisdrone.export.onnx import export_input_size

    assert export_input_size(320, 32, (1080, 1920)) == (192, 320)
    assert export_input_size(320, 32, (512, 640)) == (256, 320)
    assert export_input_size(320, 32) == (320, 320)


def test_input_size_must_fit_the_windows(tmp_path):
    with pytest.raises(ExportError, match="multiple of 32"):
        export_onnx(tiny_model(), tmp_path, img_size=100)


def test_export_command_half_fixed_batch(tmp_path, capsys):
    from transvisdrone.errors import ConfigError
    from transvisdrone.export.onnx_backend import OnnxStreamBackend

    weights = tmp_path / "tiny.safetensors"
    Detector(tiny_model(causal=True)).save(weights)
    assert main(["export", "--weights", str(weights), "--img", "64", "--half"]) == 0
    assert "temporal" in capsys.readouterr().out
    info = json.loads((tmp_path / "tiny-onnx" / "tiny.onnx.json").read_text())
    graph = onnx.load(str(tmp_path / "tiny-onnx" / info["files"]["frame"]))
    assert graph.graph.input[0].type.tensor_type.elem_type == onnx.TensorProto.FLOAT16
    assert info["dtype"] == "float16" and max(info["max_abs_error"].values()) < 2e-2
    engine = StreamingDetector(OnnxStreamBackend(tmp_path / "tiny-onnx"), num_streams=2)
    with pytest.raises(ConfigError, match="dynamic-batch"):
        engine.update([np.zeros((64, 64, 3), np.uint8)] * 2)


def test_the_verifier_rescores_the_onnxruntime_stream_as_the_pytorch_one(exported):
    from transvisdrone.export.onnx_backend import OnnxStreamBackend
    from transvisdrone.models.verifier import ClipVerifier, VerifierConfig

    model, manifest = exported
    torch.manual_seed(2)
    verifier = ClipVerifier(VerifierConfig(num_frames=3, size=16, width=8)).eval()
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(4)]
    ref = StreamingDetector.from_model(model, img_size=64, square=True, conf=0.01, verifier=verifier).predict(frames)
    got = StreamingDetector(OnnxStreamBackend(manifest), conf=0.01, verifier=verifier).predict(frames)
    alone = StreamingDetector(OnnxStreamBackend(manifest), conf=0.01).predict(frames)
    assert sum(len(d) for d in got) > 0
    for g, r, a in zip(got, ref, alone, strict=True):
        np.testing.assert_allclose(np.sort(g.scores), np.sort(r.scores), atol=1e-4)
        assert len(g) <= len(a) and (g.scores.max(initial=0) <= a.scores.max(initial=0) + 1e-6)


def test_anchor_free_export_matches_pytorch_and_streams_the_same_detections(tmp_path):
    from transvisdrone.export.onnx_backend import OnnxStreamBackend

    torch.manual_seed(0)
    model = build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125, head="anchor_free")).eval()
    manifest = export_onnx(model, tmp_path, name="free", img_size=64)
    info = json.loads(manifest.read_text())
    assert info["model_config"]["head"] == "anchor_free" and max(info["max_abs_error"].values()) < 1e-4
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(4)]
    ref = StreamingDetector.from_model(model, img_size=64, square=True, conf=0.005).predict(frames)
    got = StreamingDetector(OnnxStreamBackend(manifest), conf=0.005).predict(frames)
    assert sum(len(d) for d in got) > 0
    for g, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(np.sort(g.scores), np.sort(r.scores), atol=1e-4)
        distance = np.abs(g.boxes_xyxy[:, None] - r.boxes_xyxy[None]).max(axis=2)  # every box has a twin
        assert distance.min(axis=1).max() < 1e-2 and distance.min(axis=0).max() < 1e-2
