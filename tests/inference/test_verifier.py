"""The detection verifier: crop geometry, clip padding, the model's shapes, score fusion, its file, and
its use by `Detector` and the stream."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from transvisdrone.api import Detector
from transvisdrone.config import ModelConfig
from transvisdrone.errors import ConfigError, WeightsError
from transvisdrone.inference.postprocess import Detections
from transvisdrone.inference.verify import (
    box_log_sides,
    crop_windows,
    crops_to_tensor,
    drone_probabilities,
    fuse_scores,
    verify,
    verify_clips,
)
from transvisdrone.models import build_model
from transvisdrone.models.verifier import ClipVerifier, VerifierConfig
from transvisdrone.weights.format import save_weights
from transvisdrone.weights.safetensors_file import read_header
from transvisdrone.weights.verifier_file import copy_verifier, load_verifier, save_verifier


def frame_with_square(x1: int, y1: int, x2: int, y2: int, value: int = 255) -> np.ndarray:
    frame = np.zeros((120, 160, 3), np.uint8)
    frame[y1:y2, x1:x2] = value
    return frame


def test_crop_is_centred_on_the_box_and_scaled_by_context() -> None:
    cfg = VerifierConfig(num_frames=1, size=40, context=2.0, min_side=8)
    crop = crop_windows([frame_with_square(60, 40, 80, 60)], np.array([[60, 40, 80, 60]], np.float32), cfg)
    assert crop.shape == (1, 1, 40, 40, 3)
    lit = np.argwhere(crop[0, 0, :, :, 0] > 127)
    # a 20 px box in a 40 px window resized to 40 px fills the middle half
    assert lit.min(0).tolist() == [10, 10] and lit.max(0).tolist() == [29, 29]


def test_small_boxes_get_the_minimum_side_and_border_pixels_are_black() -> None:
    cfg = VerifierConfig(num_frames=1, size=32, context=2.0, min_side=32)
    frame = np.full((120, 160, 3), 200, np.uint8)
    crop = crop_windows([frame], np.array([[0, 0, 4, 4]], np.float32), cfg)[0, 0]
    # a 32 px window centred on (2, 2): its upper-left 14 px lie outside the frame
    assert crop[:13, :13].max() == 0 and crop[20:, 20:].min() == 200


def test_short_clips_repeat_their_oldest_frame_and_grey_frames_are_accepted() -> None:
    cfg = VerifierConfig(num_frames=3, size=16)
    first, last = frame_with_square(60, 40, 80, 60, 100), frame_with_square(60, 40, 80, 60, 200)
    crops = crop_windows([first[:, :, 0], last[:, :, 0]], np.array([[60, 40, 80, 60]], np.float32), cfg)
    assert crops.shape == (1, 3, 16, 16, 3)
    assert [int(crops[0, t, 8, 8, 0]) for t in range(3)] == [100, 100, 200]


def test_model_scores_each_crop_clip() -> None:
    cfg = VerifierConfig(num_frames=5, size=40, width=8)
    model = ClipVerifier(cfg)
    crops = crops_to_tensor(np.zeros((3, 5, 40, 40, 3), np.uint8))
    assert crops.shape == (3, 5, 3, 40, 40)
    assert model(crops, torch.zeros(3)).shape == (3,)
    frames = [frame_with_square(60, 40, 80, 60)] * 5
    probabilities = drone_probabilities(model, frames, np.array([[60, 40, 80, 60], [0, 0, 10, 10]], np.float32))
    assert probabilities.shape == (2,) and ((probabilities > 0) & (probabilities < 1)).all()
    assert drone_probabilities(model, frames, np.zeros((0, 4), np.float32)).shape == (0,)


def test_box_log_sides_reads_the_longer_side() -> None:
    assert box_log_sides(np.array([[0, 0, 16, 4], [5, 5, 7, 13]])).tolist() == [4.0, 3.0]


def test_fuse_scores_only_lowers_scores() -> None:
    scores, probabilities = np.array([0.64, 0.5]), np.array([0.25, 1.0])
    assert fuse_scores(scores, probabilities, 1.0) == pytest.approx([0.16, 0.5])
    assert fuse_scores(scores, probabilities, 0.5) == pytest.approx([0.32, 0.5])
    assert fuse_scores(scores, probabilities, 0.0) == pytest.approx(scores)
    with pytest.raises(ValueError, match="power"):
        fuse_scores(scores, probabilities, -1.0)


class ConstantVerifier(ClipVerifier):
    """A verifier whose probability is 1 for crops with a bright centre and 0 otherwise."""

    def forward(self, crops: torch.Tensor, log_sides: torch.Tensor) -> torch.Tensor:
        centre = crops[:, -1, :, crops.shape[-2] // 2, crops.shape[-1] // 2].mean(1)
        return torch.where(centre > 0.5, 20.0, -20.0)


def test_verify_rescores_the_best_detections_and_drops_the_rest() -> None:
    model = ConstantVerifier(VerifierConfig(num_frames=2, size=16))
    frames = [frame_with_square(60, 40, 80, 60)] * 2
    boxes = np.array([[60, 40, 80, 60], [0, 0, 10, 10], [100, 80, 110, 90], [62, 42, 78, 58]], np.float32)
    detections = Detections(boxes, np.array([0.6, 0.9, 0.1, 0.3], np.float32), np.zeros(4, np.int64))
    kept = verify(model, frames, detections, conf=0.2, top=3)
    # the dark box (0.9) is vetoed, the one under conf (0.1) dropped, the two on the square kept
    assert kept.scores == pytest.approx([0.6, 0.3])
    assert kept.boxes_xyxy.tolist() == [[60, 40, 80, 60], [62, 42, 78, 58]]
    assert len(verify(model, frames, detections, conf=0.2, top=1)) == 0  # only the best (vetoed) one looked at


def test_verify_clips_batches_equal_one_clip_at_a_time() -> None:
    torch.manual_seed(0)
    model = ClipVerifier(VerifierConfig(num_frames=2, size=16, width=4)).eval()
    clips = [[frame_with_square(60, 40, 80, 60)] * 2, [frame_with_square(10, 10, 30, 30)] * 2,
             [frame_with_square(50, 50, 70, 70)] * 2]
    boxes = np.array([[60, 40, 80, 60], [0, 0, 10, 10], [10, 10, 30, 30]], np.float32)
    detections = [Detections(boxes, np.array([0.6, 0.9, 0.3], np.float32), np.zeros(3, np.int64)),
                  Detections(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64)),
                  Detections(boxes[:2], np.array([0.05, 0.5], np.float32), np.zeros(2, np.int64))]
    batched = verify_clips(model, clips, detections, conf=0.1)
    for clip, det, got in zip(clips, detections, batched, strict=True):
        one = verify(model, clip, det, conf=0.1)
        assert got.boxes_xyxy.tolist() == one.boxes_xyxy.tolist()
        assert got.scores == pytest.approx(one.scores, abs=1e-6)


def test_verifier_file_round_trip_and_clear_errors(tmp_path: Path) -> None:
    model = ClipVerifier(VerifierConfig(num_frames=3, size=24, width=8, power=2.0))
    save_verifier(model, tmp_path / "v.safetensors", {"note": "test"})
    loaded = load_verifier(tmp_path / "v.safetensors")
    assert loaded.cfg == model.cfg and not loaded.training
    for name, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], value)
    with pytest.raises(WeightsError, match="not found"):
        load_verifier(tmp_path / "missing.safetensors")
    save_weights(build_model(ModelConfig.preset("n", num_frames=3)), tmp_path / "detector.safetensors")
    with pytest.raises(WeightsError, match="not a transvisdrone verifier"):
        load_verifier(tmp_path / "detector.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"junk")
    with pytest.raises(WeightsError, match="not a readable safetensors file"):
        load_verifier(tmp_path / "junk.safetensors")


def test_copy_verifier_with_power_keeps_tensors_and_metadata_and_changes_the_fused_scores(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = ClipVerifier(VerifierConfig(num_frames=2, size=16, width=4)).eval()
    save_verifier(model, tmp_path / "v.safetensors", {"crops": "12"})
    assert copy_verifier(tmp_path / "v.safetensors", tmp_path / "v2.safetensors", power=2.5).power == 1.0
    strict = load_verifier(tmp_path / "v2.safetensors")
    assert strict.cfg == VerifierConfig(num_frames=2, size=16, width=4, power=2.5)
    for name, value in model.state_dict().items():
        assert torch.equal(strict.state_dict()[name], value)
    meta, _ = read_header(tmp_path / "v2.safetensors", "verifier file")
    assert meta["crops"] == "12" and meta["power_set_from"] == "1"
    frames = [frame_with_square(60, 40, 80, 60)] * 2
    detections = Detections(np.array([[60, 40, 80, 60]], np.float32), np.array([0.8], np.float32),
                            np.zeros(1, np.int64))
    p = verify(model, frames, detections, conf=0.0).scores[0] / 0.8
    assert verify(strict, frames, detections, conf=0.0).scores[0] == pytest.approx(0.8 * p ** 2.5, rel=1e-5)
    with pytest.raises(ConfigError, match="power"):
        copy_verifier(tmp_path / "v.safetensors", tmp_path / "v3.safetensors", power=17.0)
    assert not (tmp_path / "v3.safetensors").exists()
    with pytest.raises(WeightsError, match="not found"):
        copy_verifier(tmp_path / "missing.safetensors", tmp_path / "v3.safetensors", power=2.0)


def test_detector_and_stream_apply_the_verifier(confident_model) -> None:
    frames = [frame_with_square(70, 50, 90, 70)] * 4
    plain = Detector(confident_model)
    model = ConstantVerifier(VerifierConfig(num_frames=confident_model.cfg.num_frames, size=16))
    checked = Detector(confident_model, verifier=model)
    alone, verified = plain.predict(frames, img_size=128, conf=0.01), checked.predict(frames, img_size=128, conf=0.01)
    for before, after in zip(alone, verified, strict=True):
        centre = (after.boxes_xyxy[:, :2] + after.boxes_xyxy[:, 2:]) / 2
        assert ((centre >= [70, 50]) & (centre < [90, 70])).all()
        assert 0 < len(after) < len(before)  # the detections off the square are vetoed
    streamed = list(checked.stream(frames, img_size=128, conf=0.01))
    for result, after in zip(streamed, verified, strict=True):
        np.testing.assert_allclose(result.detections.scores, after.scores, rtol=1e-4, atol=1e-6)
    with pytest.raises(ConfigError, match="more than the detector"):
        Detector(confident_model, verifier=ClipVerifier(VerifierConfig(num_frames=confident_model.cfg.num_frames + 1)))
