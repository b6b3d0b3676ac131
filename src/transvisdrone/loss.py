"""YOLOv5's loss over every frame of every clip (CIoU box, BCE objectness with IoU targets, BCE class).

The paper prints squared-error YOLOv1 formulas, but its numbers come from YOLOv5's loss; this is
that loss, with anchor-ratio matching (`anchor_t`), two neighbouring cells per target and the
per-level objectness balance [4, 1, 0.4], applied to the T frames of each clip. Frames without
targets contribute objectness negatives only. The anchor-free head has its own loss
(`anchor_free_loss`), configured under `LossConfig.anchor_free`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import nn

from .config import from_dict, is_int
from .errors import ConfigError
from .ops import complete_iou

#: The 5 cells a target may be assigned to: its own and, by the sub-cell position, 2 neighbours.
_OFFSETS = torch.tensor([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], dtype=torch.float32) * 0.5


@dataclass
class AnchorFreeLossConfig:
    """Gains and assignment of the anchor-free head's loss (`anchor_free_loss.AnchorFreeLoss`).

    Attributes:
        box, cls, dfl: Gains of the CIoU box, BCE class and distribution focal parts.
        topk, alpha, beta: Task-aligned assignment (`assigner.TaskAlignedAssigner`).
    """

    box: float = 7.5
    cls: float = 0.5
    dfl: float = 1.5
    topk: int = 10
    alpha: float = 0.5
    beta: float = 6.0

    def __post_init__(self) -> None:
        if not is_int(self.topk, 1, 1000):
            raise ConfigError(f"loss.anchor_free.topk must be an integer in 1..1000, got {self.topk!r:.80}")


@dataclass
class LossConfig:
    """Loss gains (YOLOv5 defaults) and the weighting of frames within a clip.

    Attributes:
        box, obj, cls: Gains of the three parts (scaled by level count, classes and image size).
        anchor_t: A target matches an anchor when both w and h ratios are below this.
        key_frame_weight: Weight of the frame of interest (the last) relative to the other frames.
        key_frame_only: Train on the frame of interest alone.
        anchor_free: The loss of the anchor-free head (`ModelConfig.head = "anchor_free"`), which uses
            the two frame settings above and none of the others.
    """

    box: float = 0.05
    obj: float = 1.0
    cls: float = 0.5
    anchor_t: float = 4.0
    key_frame_weight: float = 1.0
    key_frame_only: bool = False
    anchor_free: AnchorFreeLossConfig = field(default_factory=AnchorFreeLossConfig)

    def __post_init__(self) -> None:
        if isinstance(self.anchor_free, dict):
            self.anchor_free = from_dict(AnchorFreeLossConfig, self.anchor_free)


def frame_weights(num_images: int, num_frames: int, cfg: LossConfig, device: torch.device) -> torch.Tensor:
    """Tensor[B*T] weight per image, mean 1: the last frame of each clip weighted as `cfg` says."""
    w = torch.ones(num_images // num_frames, num_frames, device=device)
    if cfg.key_frame_only:
        w[:, :-1] = 0.0
    w[:, -1] *= cfg.key_frame_weight
    return (w / w.mean()).flatten()


class YoloLoss(nn.Module):
    """Callable `loss(raw_levels, targets) -> (total, parts)`, the parts named by `part_names`.

    Args:
        anchors: Tensor[levels, A, 2] in input pixels.
        strides: Stride per level.
        num_classes: Number of classes.
        num_frames: Clip length T.
        img_size: Training input size (scales the objectness gain as YOLOv5 does).
        cfg: Gains and frame weighting.
        mean_over_processes: Maps a per-process scalar to its mean over processes. Under DDP it
            makes the box and class losses, means over matched targets, normalise by the mean
            target count over processes rather than each process's own, so N processes give the
            gradients of one process with N times the batch.
    """

    part_names = ("box", "obj", "cls")

    def __init__(self, anchors: torch.Tensor, strides: tuple[int, ...], num_classes: int, num_frames: int,
                 img_size: int, cfg: LossConfig | None = None,
                 mean_over_processes: Callable[[torch.Tensor], torch.Tensor] | None = None) -> None:
        super().__init__()
        self.cfg = cfg or LossConfig()
        self.mean_over_processes = mean_over_processes or (lambda x: x)
        levels = len(strides)
        self.register_buffer("anchors", anchors / torch.tensor(strides, dtype=torch.float32).view(-1, 1, 1))
        self.num_classes, self.num_frames = num_classes, num_frames
        self.balance = {3: [4.0, 1.0, 0.4]}.get(levels, [4.0, 1.0, 0.25, 0.06, 0.02])[:levels]
        self.gains = (self.cfg.box * 3 / levels, self.cfg.obj * (img_size / 640) ** 2 * 3 / levels,
                      self.cfg.cls * num_classes / 80 * 3 / levels)

    def frame_weights(self, num_images: int, device: torch.device) -> torch.Tensor:
        """Tensor[B*T] weight per image, mean 1: the last frame of each clip weighted as configured."""
        return frame_weights(num_images, self.num_frames, self.cfg, device)

    def forward(self, raw_levels: list[torch.Tensor], targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Loss of one batch.

        Args:
            raw_levels: Per level Tensor[B, T, A, H, W, 5 + C] (the model's output).
            targets: Tensor[N, 6] rows `(b*T + t, class, cx, cy, w, h)`, normalised to the input size.

        Returns:
            `total` (scalar, x number of clips, as YOLOv5 scales by batch size) and
            Tensor[3] of the detached (box, obj, cls) parts.
        """
        preds = [p.flatten(0, 1).float() for p in raw_levels]  # B*T,A,H,W,5+C
        device = preds[0].device
        weights = self.frame_weights(preds[0].shape[0], device)
        lbox, lobj, lcls = (torch.zeros((), device=device) for _ in range(3))
        for i, pred in enumerate(preds):
            img, anchor, gj, gi, tbox = self.build_targets(pred.shape, targets.to(device), i)
            tobj = torch.zeros(pred.shape[:4], device=device)
            w = weights[img]
            count = self.mean_over_processes(w.sum()).clamp(min=1e-9)  # every process calls it
            if img.numel():
                pxy, pwh, _, pcls = pred[img, anchor, gj, gi].split((2, 2, 1, self.num_classes), 1)
                pbox = torch.cat((pxy.sigmoid() * 2 - 0.5, (pwh.sigmoid() * 2) ** 2 * self.anchors[i][anchor]), 1)
                box_loss = 1.0 - complete_iou(pbox, tbox[:, 1:])
                lbox = lbox + (box_loss * w).sum() / count
                tobj[img, anchor, gj, gi] = (1.0 - box_loss).detach().clamp(0)
                if self.num_classes > 1:
                    tcls = torch.zeros_like(pcls)
                    tcls[torch.arange(len(img), device=device), tbox[:, 0].long()] = 1.0
                    bce = nn.functional.binary_cross_entropy_with_logits(pcls, tcls, reduction="none").mean(1)
                    lcls = lcls + (bce * w).sum() / count
            obj = nn.functional.binary_cross_entropy_with_logits(pred[..., 4], tobj, reduction="none")
            lobj = lobj + (obj.mean((1, 2, 3)) * weights).mean() * self.balance[i]
        parts = torch.stack((lbox * self.gains[0], lobj * self.gains[1], lcls * self.gains[2]))
        clips = preds[0].shape[0] // self.num_frames
        return parts.sum() * clips, parts.detach()

    def build_targets(self, shape: torch.Size, targets: torch.Tensor, level: int):
        """Assign targets to (image, anchor, cell) at one level, YOLOv5-style.

        Returns:
            image, anchor, grid-y, grid-x index tensors [M], and Tensor[M, 5] of
            (class, x offset in cell, y offset, w, h) in grid units.
        """
        _, num_anchors, h, w, _ = shape
        anchors = self.anchors[level]  # A,2 grid units
        gain = torch.tensor([1, 1, w, h, w, h], device=targets.device, dtype=torch.float32)
        t = targets.float() * gain  # N,6 in grid units
        t = torch.cat((t.repeat(num_anchors, 1, 1), torch.arange(num_anchors, device=targets.device).float()
                       .view(-1, 1, 1).expand(-1, len(targets), 1)), 2)  # A,N,7
        ratio = t[..., 4:6] / anchors[:, None]
        t = t[torch.max(ratio, 1 / ratio).max(2).values < self.cfg.anchor_t]  # M,7
        gxy = t[:, 2:4]
        gxi = torch.tensor([w, h], device=targets.device) - gxy
        j, k = ((gxy % 1 < 0.5) & (gxy > 1)).T
        left, m = ((gxi % 1 < 0.5) & (gxi > 1)).T
        mask = torch.stack((torch.ones_like(j), j, k, left, m))  # 5,M
        t = t.repeat(5, 1, 1)[mask]
        offsets = (torch.zeros_like(gxy)[None] + _OFFSETS.to(targets.device)[:, None])[mask]
        gij = (t[:, 2:4] - offsets).long()
        gi, gj = gij[:, 0].clamp(0, w - 1), gij[:, 1].clamp(0, h - 1)
        tbox = torch.cat((t[:, 1:2], t[:, 2:4] - torch.stack((gi, gj), 1), t[:, 4:6]), 1)
        return t[:, 0].long(), t[:, 6].long(), gj, gi, tbox
