"""A decoded-frame cache at training resolution (`cache_max_side`): smaller frames, same targets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from transvisdrone.api import Detector
from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.data.cache import cache_folder
from transvisdrone.data.config import AugmentConfig, DataConfig
from transvisdrone.data.dataset import build_dataset
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split
from transvisdrone.engine.evaluation import eval_settings, evaluate_videos
from transvisdrone.errors import ConfigError


def _targets_xyxy(sample) -> np.ndarray:  # noqa: ANN001 - a ClipSample
    rows = sample.targets[:, 2:].numpy()
    return np.concatenate([rows[:, :2] - rows[:, 2:] / 2, rows[:, :2] + rows[:, 2:] / 2], axis=1)


def test_shrunk_cache_stores_small_frames_and_keeps_label_pixels(synth_yaml: Path, cache_dir: str) -> None:
    video = load_split(load_dataset_spec(synth_yaml), "train", cache_dir, cache_max_side=64)[0]
    assert video.frame_size == (96, 128)  # the labels' pixels: the source's size
    assert video.reader.stored_size == (48, 64) and video.frame(5).shape == (48, 64, 3)
    frames_file = cache_folder(Path(cache_dir), video.reader.path, 64) / "frames.u8"
    assert frames_file.stat().st_size == video.num_frames * 48 * 64 * 3
    full = load_split(load_dataset_spec(synth_yaml), "train", cache_dir)[0]
    assert full.frame(5).shape == (96, 128, 3)  # a separate full-size entry, not overwritten


def test_data_check_can_use_the_training_cache_size(synth_yaml: Path, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    assert main(["data", "check", str(synth_yaml), "--cache-dir", str(cache), "--cache-max-side", "64"]) == 0
    folders = [f.name for f in cache.iterdir()]
    assert folders and all(name.endswith("-64") for name in folders)  # no full-size entry decoded


@pytest.mark.parametrize("mosaic", [0.0, 1.0])
def test_training_targets_match_the_full_size_cache(synth_yaml: Path, cache_dir: str, mosaic: float) -> None:
    aug = AugmentConfig.off()
    aug.mosaic = mosaic
    kw = dict(img_size=64, cache_dir=cache_dir, augment=aug, seed=3)
    full = build_dataset(synth_yaml, "train", DataConfig(**kw), train=True, num_frames=3)
    small = build_dataset(synth_yaml, "train", DataConfig(cache_max_side=64, **kw), train=True, num_frames=3)
    compared = 0
    for item in range(6):
        a, b = full[item], small[item]
        assert a.targets.shape == b.targets.shape and a.frames.tolist() == b.frames.tolist()
        compared += len(a.targets)
        # same boxes up to the rounding of the shrunk frame (one input pixel)
        assert np.allclose(_targets_xyxy(a) * 64, _targets_xyxy(b) * 64, atol=1.0)
        assert (a.clip.float() - b.clip.float()).abs().mean() < 12  # same picture, other resampling
    assert compared > 0


def test_evaluation_reads_a_shrunk_cache(synth_yaml: Path, cache_dir: str) -> None:
    spec = load_dataset_spec(synth_yaml)
    detector = Detector.from_config(ModelConfig.preset("n", num_frames=2), "cpu")
    settings = eval_settings(img_size=64, conf=0.001)
    shrunk = load_split(spec, "val", cache_dir, cache_max_side=64)
    small = evaluate_videos(detector, shrunk, 6, settings, progress=False)
    full = evaluate_videos(detector, load_split(spec, "val", None), 6, settings, progress=False)
    assert len(small.truths) == len(full.truths) > 0
    for a, b in zip(small.truths, full.truths, strict=True):
        assert np.allclose(a.boxes_xyxy, b.boxes_xyxy)  # ground truth stays in source pixels
    boxes = np.concatenate([p.boxes_xyxy for p in small.predictions])
    assert len(boxes) and boxes[:, 2].max() > 64 and boxes[:, 2].max() <= 128  # mapped to source pixels


def test_cache_max_side_below_img_size_refused() -> None:
    with pytest.raises(ConfigError, match="cache_max_side"):
        DataConfig(img_size=320, cache_max_side=256)
