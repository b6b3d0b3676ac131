"""The Detector API: predict on frames, clip fallback, agreement with the clip model."""

import json

import numpy as np
import pytest
import torch

from transvisdrone.api import Detector
from transvisdrone.config import ModelConfig, TemporalConfig
from transvisdrone.data.clips import clip_indices
from transvisdrone.data.letterbox import letterbox_params
from transvisdrone.errors import ConfigError, WeightsError
from transvisdrone.inference.clip_runner import frame_to_tensor
from transvisdrone.inference.postprocess import postprocess
from transvisdrone.inference.raw_decoding import raw_decoder


def test_causal_clip_puts_the_frame_of_interest_last_and_repeats_the_first_frame():
    assert clip_indices(10, 5) == [6, 7, 8, 9, 10]
    assert clip_indices(2, 5) == [0, 0, 0, 1, 2]
    assert clip_indices(9, 3, stride=4) == [1, 5, 9]


def test_predict_equals_running_the_clip_model_frame_by_frame():
    torch.manual_seed(0)
    det = Detector.from_config(ModelConfig.preset("n", num_frames=3, width_multiple=0.125))
    with torch.no_grad():  # distinct scores everywhere, so NMS order is well defined
        for conv in det.model.head.m:
            conv.bias.normal_(0.0, 2.0)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (70, 90, 3), dtype=np.uint8) for _ in range(5)]
    results = det.predict(frames, img_size=64, conf=0.2, batch_size=2)
    assert len(results) == 5
    box = letterbox_params((70, 90), 64, 32, square=False)
    tensors = torch.stack([frame_to_tensor(f, box) for f in frames])
    for f in (0, 4):
        clip = tensors[clip_indices(f, 3)][None]
        with torch.no_grad():
            raw = [o[:, -1] for o in det.model(clip)]
        expected = postprocess(raw, raw_decoder(det.cfg), [box], conf_threshold=0.2)[0]
        assert len(expected) > 3
        np.testing.assert_allclose(_rows(results[f]), _rows(expected), atol=1e-3)


def _rows(det):
    """(score, box) rows in a canonical order, so ties in score cannot reorder the comparison: by box
    (rounded to 0.01 px, so that float noise cannot flip a key), then by score."""
    rows = np.column_stack([det.scores, det.boxes_xyxy])
    keys = rows.round(2)
    return rows[np.lexsort((keys[:, 0], keys[:, 4], keys[:, 3], keys[:, 2], keys[:, 1]))]


def test_predict_takes_grey_frames_and_rejects_bad_shapes():
    det = Detector.from_config(ModelConfig.preset("n", num_frames=1, width_multiple=0.125))
    assert len(det.predict(np.zeros((2, 64, 64), np.uint8), img_size=64)) == 2
    with pytest.raises(ValueError, match="H x W x 3"):
        det.predict([np.zeros((64, 64, 4), np.uint8)], img_size=64)


def test_classes_are_chosen_by_name_or_index():
    torch.manual_seed(0)
    cfg = ModelConfig.preset("n", num_frames=1, width_multiple=0.125, num_classes=2, names=["drone", "bird"])
    assert cfg.class_indices(["bird"]) == (1,) and cfg.class_indices(["0", 1]) == (0, 1)
    assert cfg.class_indices(None) is None
    with pytest.raises(ConfigError, match=r"class 'plane' is not one of the model's classes \['drone', 'bird'\]"):
        cfg.class_indices(["plane"])
    with pytest.raises(ConfigError, match="class '2' is not one"):
        cfg.class_indices(["2"])
    det = Detector.from_config(cfg)
    with torch.no_grad():
        for conv in det.model.head.m:
            conv.bias.normal_(0.0, 2.0)
    frames = np.random.default_rng(0).integers(0, 255, (2, 64, 64, 3), dtype=np.uint8)
    every = det.predict(frames, img_size=64, conf=0.2)
    birds = det.predict(frames, img_size=64, conf=0.2, classes=["bird"])
    assert {0, 1} <= set(np.concatenate([d.classes for d in every]).tolist())
    for all_classes, only in zip(every, birds, strict=True):
        assert only.classes.tolist() == [1] * len(only) and len(only) == int((all_classes.classes == 1).sum())


@pytest.mark.parametrize("trained", [320, 256])
def test_from_weights_runs_at_the_size_the_weights_were_trained_at(trained, tmp_path, monkeypatch):
    import transvisdrone.inference.clip_runner as clip_runner
    from transvisdrone.models import build_model
    from transvisdrone.weights.format import save_weights
    from transvisdrone.weights.setup import InferenceSetup

    path = tmp_path / "w.safetensors"
    save_weights(build_model(ModelConfig.preset("n", num_frames=2, width_multiple=0.125)), path,
                 metadata=InferenceSetup(trained).to_metadata())
    sizes = []
    original = clip_runner.frame_to_tensor
    monkeypatch.setattr(clip_runner, "frame_to_tensor", lambda frame, box: sizes.append(box.input_size)
                        or original(frame, box))
    frames = [np.zeros((480, 640, 3), np.uint8)] * 2
    detector = Detector.from_weights(path)
    detector.predict(frames)
    list(detector.stream(frames))
    assert {width for _, width in sizes} == {trained}  # 640x480 letterboxed to the trained longer side
    sizes.clear()
    detector.predict(frames, img_size=128)  # an explicit size overrides the weights' own
    assert {width for _, width in sizes} == {128}


def test_weights_name_their_verifier_and_from_weights_loads_it_for_any_path(tmp_path):
    from transvisdrone.models import build_model
    from transvisdrone.models.verifier import ClipVerifier, VerifierConfig
    from transvisdrone.weights.format import save_weights
    from transvisdrone.weights.setup import InferenceSetup
    from transvisdrone.weights.verifier_file import save_verifier

    model = build_model(ModelConfig.preset("n", num_frames=2, width_multiple=0.125))
    save_verifier(ClipVerifier(VerifierConfig(num_frames=2, width=4)), tmp_path / "v.safetensors")
    setup = InferenceSetup(320, verifier="v.safetensors")
    save_weights(model, tmp_path / "w.safetensors", metadata=setup.to_metadata())
    assert Detector.from_weights(tmp_path / "w.safetensors").verifier.cfg.width == 4
    assert Detector.from_weights(tmp_path / "w.safetensors", verifier=False).verifier is None
    (tmp_path / "v.safetensors").unlink()
    with pytest.raises(WeightsError, match=r"w.safetensors: the verifier these weights name, .*v.safetensors, is miss"):
        Detector.from_weights(tmp_path / "w.safetensors")
    for hostile in ("../v.safetensors", "/etc/passwd", ".hidden"):
        save_weights(model, tmp_path / "bad.safetensors", metadata={"inference": json.dumps(
            {"version": 1, "img_size": 320, "native_resolution": False, "verifier": hostile})})
        with pytest.raises(WeightsError, match="inference verifier must be a file name beside the weights"):
            Detector.from_weights(tmp_path / "bad.safetensors")


def test_a_bf16_model_predicts_as_its_fp32_original():
    torch.manual_seed(0)
    det = Detector.from_config(ModelConfig.preset("n", num_frames=2, width_multiple=0.125))
    with torch.no_grad():
        for conv in det.model.head.m:
            conv.bias.normal_(0.0, 2.0)
    frames = [np.random.default_rng(i).integers(0, 255, (64, 64, 3), dtype=np.uint8) for i in range(3)]
    full = det.predict(frames, img_size=64, conf=0.3)
    low = Detector(det.model.to(torch.bfloat16)).predict(frames, img_size=64, conf=0.3)
    for a, b in zip(full, low, strict=True):  # bf16 keeps 8 bits: compare the best, away from the threshold
        assert len(a) > 10 and abs(len(a) - len(b)) <= 0.2 * len(a)
        np.testing.assert_allclose(np.sort(b.scores)[-10:], np.sort(a.scores)[-10:], atol=0.05)


def test_a_temporal_window_shorter_than_the_clip_takes_the_full_clip_pass_and_remembers_it():
    from transvisdrone.inference.clip_runner import ClipRunner, InferenceSettings

    torch.manual_seed(0)
    cfg = ModelConfig.preset("n", num_frames=3, width_multiple=0.125,
                             temporal=TemporalConfig(window_size=(2, 8, 8), shift_size=(1, 4, 4)))
    det = Detector.from_config(cfg)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (64, 64, 3), dtype=np.uint8) for _ in range(3)]
    box = letterbox_params((64, 64), 64, 32, square=False)
    runner = ClipRunner(det.model, InferenceSettings(64))
    with torch.no_grad():
        feats = runner.extract(frames, box)  # per level [1, 3, C, H, W]: one view, one clip of 3 frames
        newest = runner.temporal(det.model, [level[0][None] for level in feats])
        clip_model = det.model.mix(det.model.extract(torch.stack([frame_to_tensor(f, box) for f in frames])))
    for got, want in zip(newest, clip_model, strict=True):
        torch.testing.assert_close(got[0, -1], want[-1], atol=1e-4, rtol=1e-4)
    assert None in runner.temporal.plans.values()  # the failed plan is kept, not tried again per batch
