"""Building what a run needs: datasets, the model with its initial weights, the loaders."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch.utils.data import DataLoader, DistributedSampler

from ..anchor_free_loss import AnchorFreeLoss
from ..data.dataset import ClipDataset, build_dataset, collate_clips
from ..data.dataset_yaml import load_dataset_spec
from ..errors import ConfigError, WeightsError
from ..loss import YoloLoss
from ..models import TransVisDrone, build_model
from ..weights.format import load_matching, load_weights
from ..weights.yolov5 import convert_yolov5
from .autoanchor import label_sizes, refit_if_needed
from .train_config import TrainConfig


def build_datasets(cfg: TrainConfig, data_yaml: str | Path) -> tuple[ClipDataset, ClipDataset | None]:
    """The train split (augmented) and, when the YAML has one, the val split (letterbox only)."""
    spec = load_dataset_spec(data_yaml)
    train = build_dataset(data_yaml, "train", cfg.data, train=True, num_frames=cfg.model.num_frames)
    if not spec.splits.get("val"):
        return train, None
    return train, build_dataset(data_yaml, "val", cfg.data, train=False, num_frames=cfg.model.num_frames)


def initial_model(cfg: TrainConfig, train_set: ClipDataset, log: bool,
                  initial: dict[str, torch.Tensor] | None) -> TransVisDrone:
    """The model for a new run: class names from the data, anchors refit if needed (the YOLOv5 head's
    only), and the tensors of `initial` (`initial_state(cfg.weights)`, read before any data work)
    where names and shapes agree."""
    model_cfg = dataclasses.replace(cfg.model, num_classes=len(train_set.names), names=list(train_set.names))
    if cfg.autoanchor and model_cfg.head == "yolov5":
        sizes = label_sizes(train_set.videos, cfg.data.img_size)
        anchors, before, after = refit_if_needed(sizes, model_cfg.anchors, cfg.loss.anchor_t, seed=cfg.seed)
        if log:
            note = f", refit by k-means to {after:.3f}" if anchors is not model_cfg.anchors else ""
            print(f"anchors: best possible recall {before:.3f} on {len(sizes)} boxes{note}")
        model_cfg.anchors = anchors
    torch.manual_seed(cfg.seed)
    model = build_model(model_cfg)
    if initial is not None:
        counts = load_matching(model, initial, source=cfg.weights)
        if log:
            print(f"initial weights {cfg.weights}: {counts['loaded']} tensors loaded, "
                  f"{counts['partial']} partly, {counts['skipped']} fresh")
    return model


def build_loss(model: TransVisDrone, cfg: TrainConfig,
               mean_over_processes: Callable[[torch.Tensor], torch.Tensor] | None) -> YoloLoss | AnchorFreeLoss:
    """The loss of `model`'s head: YOLOv5's, or the anchor-free head's (`ModelConfig.head`)."""
    mcfg = model.cfg
    if mcfg.head == "anchor_free":
        return AnchorFreeLoss(mcfg.strides, mcfg.num_classes, mcfg.num_frames, cfg.loss, mean_over_processes)
    return YoloLoss(model.head.anchors, mcfg.strides, mcfg.num_classes, mcfg.num_frames, cfg.data.img_size,
                    cfg.loss, mean_over_processes)


def initial_state(path: str, num_frames: int) -> dict[str, torch.Tensor]:
    """Tensors of a transvisdrone .safetensors file or an official YOLOv5 .pt checkpoint."""
    if path.endswith(".pt"):
        return convert_yolov5(path, num_frames)[1]
    if path.endswith(".safetensors"):
        return load_weights(path)[1]
    raise WeightsError(f"{path}: initial weights must be a .safetensors file or a YOLOv5 .pt checkpoint")


class ResumableSampler(DistributedSampler):
    """A DistributedSampler that can skip the first `skip_samples` of an epoch (resuming inside it)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.skip_samples = 0

    def skip(self, samples: int) -> None:
        """Leave out the first `samples` of the next epochs' orders (0: none)."""
        self.skip_samples = samples

    def __iter__(self):
        return itertools.islice(super().__iter__(), self.skip_samples, None)

    def __len__(self) -> int:
        return super().__len__() - self.skip_samples


def train_loader(dataset: ClipDataset, cfg: TrainConfig, rank: int, world: int) -> DataLoader:
    """Shuffled by a DistributedSampler (one shared seed; a single process is rank 0 of 1)."""
    sampler = ResumableSampler(dataset, num_replicas=world, rank=rank, shuffle=True, seed=cfg.seed,
                                 drop_last=True)
    if len(dataset) < cfg.batch * world:
        raise ConfigError(f"the train split has {len(dataset)} clips, fewer than one batch of "
                          f"{cfg.batch} x {world} process(es)")
    return DataLoader(dataset, batch_size=cfg.batch, sampler=sampler, num_workers=cfg.workers,
                      collate_fn=collate_clips, drop_last=True, pin_memory=torch.cuda.is_available())


def freeze_norm_layers(model: torch.nn.Module) -> None:
    """BatchNorm in eval mode with frozen affine parameters (see `TrainConfig.freeze_norm`)."""
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.eval()
            for p in m.parameters():
                p.requires_grad_(False)

