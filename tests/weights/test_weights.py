"""Safetensors weights: round trip, config metadata, partial loading, clear errors."""

import json

import pytest
import torch
from safetensors.torch import save_file

from transvisdrone.api import Detector
from transvisdrone.config import ModelConfig
from transvisdrone.errors import WeightsError
from transvisdrone.models import build_model
from transvisdrone.weights.format import load_matching, load_weights, save_weights


def tiny(**kw) -> ModelConfig:
    return ModelConfig.preset("n", width_multiple=0.125, **kw)


def test_round_trip_rebuilds_the_same_model_from_the_file_alone(tmp_path):
    torch.manual_seed(1)
    model = build_model(tiny(num_frames=3, num_classes=2, names=["drone", "bird"], p2=True)).eval()
    path = tmp_path / "w.safetensors"
    save_weights(model, path)
    det = Detector.from_weights(path)
    assert det.cfg == model.cfg and det.cfg.names == ["drone", "bird"]
    clip = torch.rand(1, 3, 3, 64, 64)
    with torch.no_grad():
        for a, b in zip(model(clip), det.model(clip), strict=True):
            torch.testing.assert_close(a, b, atol=0, rtol=0)
    assert not list(tmp_path.glob(".w.safetensors*"))  # the temporary file was renamed away


def test_single_frame_weights_fill_a_temporal_model_and_warn_on_class_mismatch():
    single = build_model(tiny(num_frames=1, num_classes=80))
    clip_model = build_model(tiny(num_frames=5, num_classes=1))
    before = {k: v.clone() for k, v in clip_model.state_dict().items() if k.startswith("temporal")}
    with pytest.warns(UserWarning, match="class count differs"):
        counts = load_matching(clip_model, single.state_dict(), source="coco")
    assert counts["partial"] == 6  # 3 head convs x (weight, bias)
    own = clip_model.state_dict()
    for k, v in single.state_dict().items():
        if not k.startswith("head."):
            torch.testing.assert_close(own[k], v)
    head_w = own["head.m.0.weight"].view(3, 6, -1)
    src_w = single.state_dict()["head.m.0.weight"].view(3, 85, -1)
    torch.testing.assert_close(head_w[:, :5], src_w[:, :5])
    for k, v in before.items():
        torch.testing.assert_close(own[k], v)  # temporal blocks untouched


def test_corrupt_truncated_and_foreign_files_get_clear_errors(tmp_path):
    good = tmp_path / "good.safetensors"
    save_weights(build_model(tiny(num_frames=1)), good)
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(WeightsError, match="truncated.safetensors"):
        load_weights(truncated)
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"\x00" * 100)
    with pytest.raises(WeightsError, match="garbage.safetensors: not a readable safetensors"):
        load_weights(garbage)
    foreign = tmp_path / "foreign.safetensors"
    save_file({"x": torch.zeros(2)}, str(foreign))
    with pytest.raises(WeightsError, match="not transvisdrone weights"):
        load_weights(foreign)
    pickled = tmp_path / "model.pt"
    torch.save({"a": torch.zeros(1)}, pickled)
    with pytest.raises(WeightsError, match="convert-yolov5"):
        load_weights(pickled)
    with pytest.raises(WeightsError, match="not found"):
        load_weights(tmp_path / "missing.safetensors")


def test_bad_config_metadata_is_named(tmp_path):
    path = tmp_path / "w.safetensors"
    meta = {"format": "transvisdrone-weights", "model_config": json.dumps({"scale": "q"})}
    save_file({"x": torch.zeros(1)}, str(path), metadata=meta)
    with pytest.raises(WeightsError, match="invalid model_config"):
        load_weights(path)


def test_anchor_free_weights_round_trip_and_refuse_a_config_of_another_head(tmp_path):
    from safetensors import safe_open

    torch.manual_seed(2)
    model = build_model(tiny(num_frames=2, head="anchor_free")).eval()
    path = tmp_path / "free.safetensors"
    save_weights(model, path)
    with safe_open(str(path), framework="pt") as f:
        stored = json.loads(f.metadata()["model_config"])
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    assert stored["head"] == "anchor_free"
    det = Detector.from_weights(path)
    assert det.cfg == model.cfg
    clip = torch.rand(1, 2, 3, 64, 64)
    with torch.no_grad():
        for a, b in zip(model(clip), det.model(clip), strict=True):
            torch.testing.assert_close(a, b, atol=0, rtol=0)
    for head, error in (("yolov5", "tensors do not match the stored config"), ("anchorfree", "head must be one of")):
        liar = tmp_path / f"{head}.safetensors"
        meta = {"format": "transvisdrone-weights", "model_config": json.dumps({**stored, "head": head})}
        save_file(tensors, str(liar), metadata=meta)
        with pytest.raises(WeightsError, match=error):
            load_weights(liar)
