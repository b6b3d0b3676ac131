"""The clip dataset, its collate function and loaders, on synthetic and hand-made videos."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from transvisdrone.data.config import AugmentConfig, DataConfig
from transvisdrone.data.dataset import ClipDataset, build_dataset, build_loader, collate_clips
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split
from transvisdrone.errors import DataError


def _cfg(cache_dir: str, **kw: object) -> DataConfig:
    return DataConfig(img_size=128, cache_dir=cache_dir, **kw)


def test_eval_walk_targets_map_back_to_the_original_boxes(synth_yaml: Path, cache_dir: str) -> None:
    ds = build_dataset(synth_yaml, "test", _cfg(cache_dir, eval_every=4), train=False, num_frames=3)
    assert len(ds) == 6  # frames 0, 4, ..., 20 of the one 24-frame test video
    video = ds.videos[0]
    sample = ds[1]
    assert sample.frames.tolist() == [2, 3, 4] and sample.video == "synth_003"
    assert sample.clip.shape == (3, 3, 128, 128) and sample.clip.dtype == torch.uint8
    assert np.array_equal(
        sample.clip[0].permute(1, 2, 0).numpy()[16:112, :, ::-1],
        cv2.resize(video.frame(2), (128, 96), interpolation=cv2.INTER_LINEAR),
    )
    for t, frame in enumerate(sample.frames.tolist()):
        rows = sample.targets[sample.targets[:, 0] == t, 2:].numpy() * 128
        xyxy = np.concatenate([rows[:, :2] - rows[:, 2:] / 2, rows[:, :2] + rows[:, 2:] / 2], axis=1)
        assert np.allclose(sample.letterbox.to_original(xyxy), video.boxes(frame)[0], atol=1e-3)
    assert ds[0].frames.tolist() == [0, 0, 0]  # start of the video: first frame repeated


def test_collate_layout(synth_yaml: Path, cache_dir: str) -> None:
    ds = build_dataset(synth_yaml, "train", _cfg(cache_dir, max_skip=2), train=True, num_frames=3)
    batch = collate_clips([ds[i] for i in range(4)])
    assert batch["clips"].shape == (4, 3, 3, 128, 128) and batch["clips"].dtype == torch.float32
    assert 0.0 <= batch["clips"].min() and batch["clips"].max() <= 1.0
    assert batch["frames"].shape == (4, 3) and batch["frames"].dtype == torch.int64
    assert batch["labelled"].shape == (4, 3) and batch["labelled"].all()
    targets = batch["targets"]
    assert targets.shape[1] == 6 and len(targets) > 0
    assert ((targets[:, 0] >= 0) & (targets[:, 0] < 12)).all() and (targets[:, 2:] >= 0).all()
    assert (targets[:, 2:4] <= 1).all() and len(batch["videos"]) == len(batch["letterboxes"]) == 4
    assert batch["skipped"] == 0
    strides = {int(d) for i in range(len(ds)) for d in np.diff(ds[i].frames.numpy()) if d}
    assert strides <= {1, 2, 3} and len(strides) > 1  # stride drawn from 1..max_skip+1


def test_samples_do_not_depend_on_the_worker(synth_yaml: Path, cache_dir: str) -> None:
    ds = build_dataset(synth_yaml, "train", _cfg(cache_dir), train=True, num_frames=3)
    assert torch.equal(ds[5].clip, ds[5].clip)
    serial = next(iter(build_loader(ds, 4, workers=0, shuffle=False)))
    parallel = next(iter(build_loader(ds, 4, workers=2, shuffle=False)))
    assert torch.equal(serial["clips"], parallel["clips"]) and torch.equal(
        serial["targets"], parallel["targets"]
    )
    ds.set_epoch(1)
    assert not torch.equal(ds[5].clip, serial["clips"][1].mul(255).round().to(torch.uint8))


@pytest.mark.parametrize("consistent", [True, False])
def test_mosaic_and_augment_consistent_across_the_clip(
    tmp_path: Path, cache_dir: str, consistent: bool, still_scene
) -> None:
    data = still_scene(tmp_path)
    aug = AugmentConfig(mosaic=1.0, degrees=10, translate=0.1, consistent=consistent)
    ds = build_dataset(data, "train", _cfg(cache_dir, augment=aug), train=True, num_frames=3)
    sample = ds[3]
    same = [torch.equal(sample.clip[0], sample.clip[t]) for t in (1, 2)]
    assert all(same) if consistent else not any(same)


def test_bad_frame_skipped_or_raised(tmp_path: Path, cache_dir: str, still_scene) -> None:
    data = still_scene(tmp_path)
    (tmp_path / "still" / "0002.png").write_bytes(b"broken")
    strict = build_dataset(data, "train", _cfg(cache_dir, augment=AugmentConfig.off()), train=True, num_frames=3)
    with pytest.raises(DataError, match=r"0002.png: cannot read image \(frame 2 of still"):
        strict[3]
    lenient = build_dataset(
        data, "train", _cfg(cache_dir, augment=AugmentConfig.off(), on_error="skip"), train=True, num_frames=3
    )
    with pytest.warns(UserWarning, match="skipping clip 3"):
        batch = collate_clips([lenient[i] for i in (0, 3)])
    assert batch["skipped"] == 1 and batch["clips"].shape[0] == 1


def test_negative_share_samples_negative_videos(pos_neg_yaml: Path, cache_dir: str) -> None:
    videos = load_split(load_dataset_spec(pos_neg_yaml), "train", cache_dir)
    assert (
        ClipDataset(videos, _cfg(cache_dir), train=True, num_frames=3).items[:, 0].tolist() == [1] * 24
    )  # reference: boxed only
    ds = ClipDataset(videos, _cfg(cache_dir, negative_fraction=0.2), train=True, num_frames=3)
    assert len(ds) == 30 and (ds.items[:, 0] == 0).sum() == 6
    negative = ds[int(np.flatnonzero(ds.items[:, 0] == 0)[0])]
    assert negative.video == "neg" and negative.labelled.all()


def test_epoch_size_draws_a_fresh_subset_each_epoch(synth_yaml: Path, cache_dir: str) -> None:
    full = build_dataset(synth_yaml, "train", DataConfig(img_size=64, cache_dir=cache_dir), True, num_frames=2)
    cfg = DataConfig(img_size=64, cache_dir=cache_dir, epoch_size=10)
    small = build_dataset(synth_yaml, "train", cfg, True, num_frames=2)
    assert len(full) > 10 and len(small) == 10
    first = {tuple(r) for r in small.items.tolist()}
    small.set_epoch(1)
    assert len(small) == 10 and {tuple(r) for r in small.items.tolist()} != first
    assert first <= {tuple(r) for r in full.items.tolist()}
