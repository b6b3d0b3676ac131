"""Training a verifier: box jitter, crop sets on disk, fitting, and the `verifier` command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.engine.verifier_training import (
    CropSet,
    augment,
    crop_probabilities,
    fit_verifier,
    jittered,
    load_crops,
    save_crops,
)
from transvisdrone.errors import DataError
from transvisdrone.models import build_model
from transvisdrone.models.verifier import VerifierConfig
from transvisdrone.weights.format import save_weights
from transvisdrone.weights.verifier_file import load_verifier


def test_jittered_boxes_stay_near_the_box() -> None:
    boxes = np.array([[100, 100, 120, 110]], np.float32)
    out = jittered(boxes, np.random.default_rng(0), copies=200)
    assert out.shape == (200, 4)
    centre, size = (out[:, :2] + out[:, 2:]) / 2, out[:, 2:] - out[:, :2]
    assert (np.abs(centre - [110, 105]) <= [5, 2.5]).all()  # a quarter of 20 x 10
    assert ((size >= np.array([16, 8]) - 1e-4) & (size <= np.array([25, 12.5]) + 1e-4)).all()
    assert np.ptp(centre, axis=0).min() > 1  # they do move


def separable_crops(n: int = 64) -> CropSet:
    """Crop clips whose label is whether the centre of the last frame is bright."""
    rng = np.random.default_rng(0)
    crops = rng.integers(0, 60, (n, 2, 16, 16, 3), dtype=np.uint8)
    labels = np.arange(n) % 2 == 0
    crops[labels, -1, 5:11, 5:11] = 230
    return CropSet(crops, np.full(n, 4.0, np.float32), labels, np.full(n, 0.5, np.float32),
                   np.zeros(n, np.int32), np.array(["v"]))


def test_fitting_separates_drones_from_the_rest() -> None:
    crops = separable_crops()
    model = fit_verifier(crops, VerifierConfig(num_frames=2, size=16, width=8), epochs=15, batch=16, progress=False)
    probabilities = crop_probabilities(model, crops)
    assert probabilities[crops.labels].min() > 0.5 > probabilities[~crops.labels].max()
    one_frame = fit_verifier(crops, VerifierConfig(num_frames=1, size=16, width=8), epochs=1, progress=False)
    assert one_frame.cfg.num_frames == 1 and crop_probabilities(one_frame, crops).shape == (64,)
    with pytest.raises(DataError, match="fewer than the verifier's 3"):
        fit_verifier(crops, VerifierConfig(num_frames=3, size=16), epochs=1, progress=False)
    with pytest.raises(DataError, match="drones and non-drones"):
        fit_verifier(crops.subset(crops.labels), VerifierConfig(num_frames=2, size=16), epochs=1, progress=False)


def test_sensor_augmentation_inverts_grey_clips_only_and_is_off_by_default() -> None:
    grey = torch.full((64, 2, 3, 4, 4), 0.2)
    colour = torch.full((64, 2, 3, 4, 4), 0.2)
    colour[:, :, 2] = 0.6
    crops = torch.cat([grey, colour])
    default = augment(crops, torch.Generator().manual_seed(0))
    assert torch.equal(default, augment(crops, torch.Generator().manual_seed(0), invert=0.0, gamma=0.0))
    inverted = augment(crops, torch.Generator().manual_seed(0), invert=1.0)
    # brightness gain/bias move a clip's mean by at most 0.3 * x + 0.1: 0.2 stays below 0.36, 0.8 above 0.46
    grey_means = inverted[:64, :, 0].mean((1, 2, 3))
    assert (grey_means > 0.46).all() and (default[:64, :, 0].mean((1, 2, 3)) < 0.36).all()
    assert (inverted[64:, :, 2] > inverted[64:, :, 0]).all()  # colour clips keep their order of channels
    half = augment(crops, torch.Generator().manual_seed(0), invert=0.5)[:64, :, 0].mean((1, 2, 3))
    assert 10 < int((half > 0.46).sum()) < 54
    toned = augment(grey, torch.Generator().manual_seed(0), gamma=1.0)
    assert toned.min() >= 0 and toned.max() <= 1
    assert not torch.allclose(toned, augment(grey, torch.Generator().manual_seed(0)))


def test_crop_sets_round_trip_and_bad_files_are_named(tmp_path: Path) -> None:
    crops = separable_crops(8)
    save_crops(tmp_path / "crops.npz", crops)
    loaded = load_crops(tmp_path / "crops.npz")
    for name in ("crops", "log_sides", "labels", "scores", "video", "names"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(crops, name))
    with pytest.raises(DataError, match="no such crop set"):
        load_crops(tmp_path / "none.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(DataError, match="other.npz: not a crop set"):
        load_crops(tmp_path / "other.npz")


def test_the_verifier_command_harvests_trains_and_the_detector_uses_it(synth_yaml: Path, tmp_path: Path,
                                                                      capsys) -> None:
    torch.manual_seed(0)
    model = build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125)).eval()
    with torch.no_grad():
        for conv in model.head.m:
            conv.weight.mul_(30)  # a few confident detections per frame
    weights = tmp_path / "tiny.safetensors"
    save_weights(model, weights)
    crops = tmp_path / "crops.npz"
    assert main(["verifier", "harvest", "--weights", str(weights), "--data", str(synth_yaml), "--every", "4",
                 "--img", "128", "--frames", "3", "--out", str(crops)]) == 0
    harvested = load_crops(crops)
    assert harvested.crops.shape[1:] == (3, 40, 40, 3)
    assert (harvested.scores < 0).sum() > 0 and (harvested.scores >= 0.05).sum() > 0  # boxes and detections
    assert harvested.labels[harvested.scores < 0].all()
    captured = capsys.readouterr()
    assert list(harvested.names) and "crop clips" in captured.out
    assert "frame/s" in captured.err  # the progress bar counts scored frames
    verifier = tmp_path / "verifier.safetensors"
    assert main(["verifier", "train", str(crops), "--frames", "3", "--epochs", "1", "--out", str(verifier),
                 "--no-progress"]) == 0
    assert load_verifier(verifier).cfg.num_frames == 3
    assert main(["verifier", "power", str(verifier), "2", "--out", str(tmp_path / "strict.safetensors")]) == 0
    assert load_verifier(tmp_path / "strict.safetensors").cfg.power == 2.0
    assert "with power 2 (was 1)" in capsys.readouterr().out
    assert main(["verifier", "power", str(weights), "2", "--out", str(tmp_path / "x.safetensors")]) == 2
    assert "not a transvisdrone verifier" in capsys.readouterr().err
    assert main(["val", "--weights", str(weights), "--data", str(synth_yaml), "--split", "val", "--img", "128",
                 "--verifier", str(verifier), "--out", str(tmp_path / "val"), "--no-progress",
                 "--cache-dir", str(tmp_path / "cache")]) == 0
    assert json.loads((tmp_path / "val" / "metrics.json").read_text())["settings"]["verifier"] == str(verifier)
    assert main(["verifier", "train", str(tmp_path / "none.npz")]) == 2
    assert "no such crop set" in capsys.readouterr().err
    assert main(["verifier", "train", str(crops), "--frames", "5", "--out", str(verifier), "--no-progress"]) == 2
    assert "fewer than the verifier's 5" in capsys.readouterr().err
