"""Torch dataset of clips for training and evaluation, its collate function and loader builders.

Training samples frames of interest from labelled frames (plus configurable shares of negative and
unlabelled frames), draws a stride from 1..max_skip+1 per sample and augments the clip with one
parameter draw (`AugmentConfig`). Evaluation walks every `eval_every`-th frame, letterbox only.
Every draw comes from a generator seeded by (seed, epoch, index), so a sample does not depend on
which worker loads it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, get_worker_info

from ..errors import ConfigError, DataError
from ..ops import xyxy_to_cxcywh
from .clips import Clip, clip_indices, draw_train_frames, eval_frames, frame_pools, read_clip
from .config import DataConfig
from .dataset_yaml import load_dataset_spec
from .hard_negatives import hard_negative_rows
from .issues import Issues
from .letterbox import Letterbox, letterbox_params
from .mosaic import draw_centre, mosaic_clip
from .sources import load_split
from .transforms import augment_clip, letterbox_clip
from .video import Video
from .windows import native_window


@dataclass
class ClipSample:
    """One clip ready for batching.

    Attributes:
        clip: Tensor[T, 3, H, W] uint8 RGB (H = W = img_size).
        targets: Tensor[n, 6] float rows (t, class, cx, cy, w, h), box normalised to the input size.
        video: Video name.
        frames: Tensor[T] int64 original frame indices (the frame of interest last).
        letterbox: Original -> input transform of the frame of interest's video (exact in
            evaluation; in training the letterbox before augmentation).
        labelled: Tensor[T] bool, whether each frame's boxes are known (unlabelled frames carry none).
    """

    clip: torch.Tensor
    targets: torch.Tensor
    video: str
    frames: torch.Tensor
    letterbox: Letterbox
    labelled: torch.Tensor


def _planar_rgb(frames: list[np.ndarray]) -> torch.Tensor:
    """T arrays [H, W, 3] uint8 BGR -> Tensor[T, 3, H, W] uint8 RGB.

    cv2.split into a preallocated array is about 4x faster than a numpy transpose copy.
    """
    out = np.empty((len(frames), 3, *frames[0].shape[:2]), np.uint8)
    for t, frame in enumerate(frames):
        out[t, 2], out[t, 1], out[t, 0] = cv2.split(frame)
    return torch.from_numpy(out)


def _float_batch(clips: list[torch.Tensor]) -> torch.Tensor:
    """Stack Tensor[T, 3, H, W] uint8 clips into Tensor[B, T, 3, H, W] float in [0, 1].

    In a worker process the output is allocated in shared memory, so handing the batch to the
    main process does not copy it again (as torch's default collate does).
    """
    shape = (len(clips), *clips[0].shape)
    if get_worker_info() is None:
        out = torch.empty(shape, dtype=torch.float32)
    else:
        storage = torch.UntypedStorage._new_shared(int(np.prod(shape)) * 4)
        out = torch.empty(0, dtype=torch.float32).set_(storage, 0, shape)
    for b, clip in enumerate(clips):
        out[b].copy_(clip)
    return out.div_(255)


def _to_sample(
    clip: Clip, video: str, indices: list[int], box: Letterbox, labelled: list[bool]
) -> ClipSample:
    size = clip.frames[0].shape[0]
    rows = []
    for t, (b, c) in enumerate(zip(clip.boxes, clip.classes, strict=True)):
        cxcywh = xyxy_to_cxcywh(torch.from_numpy(b).float().reshape(-1, 4)) / size
        rows.append(
            torch.cat([torch.full((len(b), 1), float(t)), torch.from_numpy(c).float()[:, None], cxcywh], 1)
        )
    return ClipSample(
        _planar_rgb(clip.frames),
        torch.cat(rows),
        video,
        torch.tensor(indices, dtype=torch.int64),
        box,
        torch.tensor(labelled, dtype=torch.bool),
    )


class ClipDataset(Dataset):
    """Clips of T frames from a list of videos.

    Args:
        videos: The split's videos (from `load_split`).
        cfg: Sampling, size and augmentation settings.
        train: Sample and augment for training; else walk frames for evaluation.
        num_frames: Clip length T, the model's (`ModelConfig.num_frames`).
        names: Class names (kept for the consumers of the dataset).
    """

    def __init__(
        self, videos: list[Video], cfg: DataConfig, train: bool, num_frames: int, names: list[str] | None = None
    ) -> None:
        if num_frames < 1:
            raise ConfigError(f"num_frames must be >= 1, got {num_frames}")
        self.videos, self.cfg, self.train, self.num_frames = videos, cfg, train, num_frames
        self.names = names or ["drone"]
        self.epoch = 0
        if train:
            self.pools = frame_pools(videos)
            if cfg.hard_negatives is not None:
                hard = hard_negative_rows(cfg.hard_negatives, videos, self.pools.negative)
                self.pools = replace(self.pools, hard_negative=hard)
            self.set_epoch(0)
        else:
            self.items = np.array(
                [(v, f) for v, video in enumerate(videos) for f in eval_frames(video, cfg.eval_every)],
                np.int64,
            ).reshape(-1, 2)

    def set_epoch(self, epoch: int) -> None:
        """Redraw the training frames for `epoch` (the background frames differ between epochs)."""
        self.epoch = epoch
        if self.train:
            rng = np.random.default_rng([self.cfg.seed, epoch, 1 << 30])
            self.items = draw_train_frames(
                self.pools, self.cfg.negative_fraction, self.cfg.unlabelled_fraction, rng,
                self.cfg.hard_negative_share,
            )
            if self.cfg.epoch_size is not None and len(self.items) > self.cfg.epoch_size:
                self.items = self.items[np.sort(rng.choice(len(self.items), self.cfg.epoch_size, replace=False))]
            if not len(self.items):
                raise DataError(
                    "no training frames: the split has no frame with a box (and negative_fraction / "
                    "unlabelled_fraction select none)"
                )

    def __len__(self) -> int:
        return len(self.items)

    def _read(
        self, v: int, frame: int, rng: np.random.Generator | None
    ) -> tuple[Clip, list[int], list[bool]]:
        stride = int(rng.integers(1, self.cfg.max_skip + 2)) if rng is not None else 1
        video = self.videos[v]
        indices = clip_indices(frame, self.num_frames, stride)
        clip = read_clip(video, indices)
        if rng is not None and self.cfg.native_windows:
            clip = native_window(clip, self.cfg.img_size, rng)
        return clip, indices, [video.is_labelled(i) for i in indices]

    def __getitem__(self, item: int) -> ClipSample | None:
        v, frame = (int(x) for x in self.items[item])
        rng = np.random.default_rng([self.cfg.seed, self.epoch, item]) if self.train else None
        try:
            return self.clip_at(v, frame, rng)
        except DataError as err:
            if self.cfg.on_error != "skip":
                raise
            warnings.warn(f"skipping clip {item}: {err}", stacklevel=2)
            return None

    def clip_at(self, v: int, frame: int, rng: np.random.Generator | None) -> ClipSample:
        """The clip whose frame of interest is `frame` of video `v`: augmented with draws from
        `rng` (mosaic partners drawn from this dataset's items), or letterboxed only if it is None."""
        size, aug = self.cfg.img_size, self.cfg.augment
        video = self.videos[v]
        clip, indices, labelled = self._read(v, frame, rng)
        box = letterbox_params(video.frame_size, size)  # recorded: maps input pixels to the labels' pixels
        # the same geometry, from the frames (or native windows) as read
        read_box = letterbox_params(clip.frames[0].shape[:2], size, scaleup=not self.cfg.native_windows)
        if rng is None:
            return _to_sample(letterbox_clip(clip, read_box), video.name, indices, box, labelled)
        if rng.random() < aug.mosaic:
            partners = [
                self._read(*(int(x) for x in self.items[j]), rng) for j in rng.integers(0, len(self.items), 3)
            ]
            t = len(indices)
            centres = (
                [draw_centre(size, rng)] * t if aug.consistent else [draw_centre(size, rng) for _ in range(t)]
            )
            clip = mosaic_clip([clip] + [p[0] for p in partners], centres, size,
                               scaleup=not self.cfg.native_windows)
            labelled = [all(flags) for flags in zip(labelled, *(p[2] for p in partners), strict=True)]
        else:
            clip = letterbox_clip(clip, read_box)
        clip, _ = augment_clip(clip, aug, size, rng)
        return _to_sample(clip, video.name, indices, box, labelled)


def collate_clips(samples: list[ClipSample | None]) -> dict[str, Any]:
    """Batch clip samples (samples that failed and were skipped arrive as None and are dropped).

    Returns:
        `clips` Tensor[B, T, 3, H, W] float RGB in [0, 1]; `targets` Tensor[N, 6] rows
        (b*T + t, class, cx, cy, w, h) normalised to the input width/height; `videos` list[str];
        `frames` LongTensor[B, T]; `letterboxes` list[Letterbox]; `labelled` BoolTensor[B, T];
        `skipped` int, the number of samples dropped.
    """
    kept = [s for s in samples if s is not None]
    if not kept:
        raise DataError(f"all {len(samples)} samples of a batch failed to load")
    t = kept[0].clip.shape[0]
    targets = []
    for b, s in enumerate(kept):
        rows = s.targets.clone()
        rows[:, 0] += b * t
        targets.append(rows)
    return {
        "clips": _float_batch([s.clip for s in kept]),
        "targets": torch.cat(targets),
        "videos": [s.video for s in kept],
        "frames": torch.stack([s.frames for s in kept]),
        "letterboxes": [s.letterbox for s in kept],
        "labelled": torch.stack([s.labelled for s in kept]),
        "skipped": len(samples) - len(kept),
    }


def build_dataset(data_yaml: str | Path, split: str, cfg: DataConfig, train: bool, num_frames: int) -> ClipDataset:
    """Open split `split` of a data YAML as a `ClipDataset` of `num_frames`-frame clips (bad videos
    skipped with one warning when `cfg.on_error == "skip"`)."""
    spec = load_dataset_spec(data_yaml)
    issues = Issues(cfg.on_error)
    videos = load_split(spec, split, cfg.cache_dir, issues, cfg.cache_max_side)
    issues.warn()
    if not videos:
        raise DataError(f"{data_yaml}: split {split!r} has no usable video")
    return ClipDataset(videos, cfg, train, num_frames, spec.names)


def build_loader(
    dataset: ClipDataset, batch_size: int, workers: int = 2, shuffle: bool | None = None
) -> DataLoader:
    """A DataLoader over `dataset` with `collate_clips`; shuffles and drops the last partial batch
    in training. Workers are not persistent, so `dataset.set_epoch` reaches them every epoch."""
    train = dataset.train if shuffle is None else shuffle
    return DataLoader(
        dataset,
        batch_size=batch_size,
        shuffle=train,
        num_workers=workers,
        collate_fn=collate_clips,
        drop_last=dataset.train,
        pin_memory=torch.cuda.is_available(),
    )
