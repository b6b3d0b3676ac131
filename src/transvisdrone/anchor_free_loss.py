"""The anchor-free head's loss over every frame of every clip: task-aligned assignment (TOOD), BCE
class loss against the normalised alignment metric, CIoU box loss and distribution focal loss (GFL,
Li et al. 2020, Sec. 3.3) weighted by it, all normalised by the sum of the class targets.

`LossConfig.key_frame_weight` and `key_frame_only` weight the frames of a clip as for YOLOv5's
loss; the gains and the assignment are `LossConfig.anchor_free`.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from .assigner import TaskAlignedAssigner
from .loss import LossConfig, frame_weights
from .ops import DFL_BINS, anchor_points, complete_iou, cxcywh_to_xyxy, dfl_distances, distances_to_xyxy, xyxy_to_cxcywh


def distribution_focal_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """GFL's DFL: -((y_r - y) log S_l + (y - y_l) log S_r), y_l and y_r the bins either side of y.

    Args:
        logits: Tensor[..., DFL_BINS] bin logits.
        target: Tensor[...] distances in bins, in [0, DFL_BINS - 1).

    Returns:
        Tensor[...] the loss of each distribution.
    """
    left = target.floor().long()
    weight_left = left + 1 - target
    log_probs = logits.log_softmax(-1)
    at = lambda index: log_probs.gather(-1, index[..., None])[..., 0]  # noqa: E731
    return -(at(left) * weight_left + at(left + 1) * (1 - weight_left))


def pad_targets(targets: torch.Tensor, num_images: int, width: int, height: int
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Targets grouped per image.

    Args:
        targets: Tensor[K, 6] rows `(image, class, cx, cy, w, h)`, normalised to the input size.
        num_images: N; width, height: The input size in pixels.

    Returns:
        Tensor[N, M] class, Tensor[N, M, 4] boxes x1, y1, x2, y2 in input pixels and Tensor[N, M]
        bool marking real targets, M the most targets of any image.
    """
    image = targets[:, 0].long()
    counts = torch.bincount(image, minlength=num_images)
    most = int(counts.max()) if len(targets) else 0
    order = image.argsort(stable=True)
    image, targets = image[order], targets[order].float()
    slot = torch.arange(len(targets), device=targets.device) - (counts.cumsum(0) - counts)[image]
    labels = torch.zeros(num_images, most, dtype=torch.long, device=targets.device)
    boxes = torch.zeros(num_images, most, 4, device=targets.device)
    valid = torch.zeros(num_images, most, dtype=torch.bool, device=targets.device)
    scale = torch.tensor([width, height, width, height], device=targets.device, dtype=torch.float32)
    labels[image, slot] = targets[:, 1].long()
    boxes[image, slot] = cxcywh_to_xyxy(targets[:, 2:6] * scale)
    valid[image, slot] = True
    return labels, boxes, valid


class AnchorFreeLoss(nn.Module):
    """Callable `loss(raw_levels, targets) -> (total, parts)`, the parts named by `part_names`.

    Args:
        strides: Stride per level.
        num_classes: Number of classes.
        num_frames: Clip length T.
        cfg: Frame weighting and, under `anchor_free`, gains and assignment.
        mean_over_processes: As for `loss.YoloLoss`: under DDP the normaliser is the mean over processes.
    """

    part_names = ("box", "cls", "dfl")

    def __init__(self, strides: tuple[int, ...], num_classes: int, num_frames: int, cfg: LossConfig | None = None,
                 mean_over_processes: Callable[[torch.Tensor], torch.Tensor] | None = None) -> None:
        super().__init__()
        self.cfg = cfg or LossConfig()
        self.mean_over_processes = mean_over_processes or (lambda x: x)
        self.strides, self.num_classes, self.num_frames = strides, num_classes, num_frames
        gains = self.cfg.anchor_free
        self.assigner = TaskAlignedAssigner(gains.topk, gains.alpha, gains.beta)

    def flatten(self, raw_levels: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Per level Tensor[B, T, 1, H_l, W_l, K] -> predictions Tensor[B*T, P, K] (fp32), their points
        Tensor[P, 2] in input pixels and strides Tensor[P, 1]."""
        preds, points, strides = [], [], []
        for raw, stride in zip(raw_levels, self.strides, strict=True):
            r = raw.flatten(0, 1).float()  # B*T,1,H,W,K
            n, _, h, w, k = r.shape
            preds.append(r.view(n, h * w, k))
            points.append(anchor_points(h, w, stride, r.device, r.dtype))
            strides.append(torch.full((h * w, 1), float(stride), device=r.device))
        return torch.cat(preds, 1), torch.cat(points), torch.cat(strides)

    def forward(self, raw_levels: list[torch.Tensor], targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Loss of one batch.

        Args:
            raw_levels: Per level Tensor[B, T, 1, H, W, 4 * DFL_BINS + C] (the model's output).
            targets: Tensor[N, 6] rows `(b*T + t, class, cx, cy, w, h)`, normalised to the input size.

        Returns:
            `total` (scalar, x number of clips, as `loss.YoloLoss`) and Tensor[3] of the detached
            (box, cls, dfl) parts.
        """
        preds, points, strides = self.flatten(raw_levels)
        n, device = preds.shape[0], preds.device
        height, width = (s * self.strides[0] for s in raw_levels[0].shape[3:5])
        box_logits, cls_logits = preds.split((4 * DFL_BINS, self.num_classes), -1)
        pred_xyxy = distances_to_xyxy(points, dfl_distances(box_logits) * strides)  # N,P,4 pixels
        labels, gt_boxes, valid = pad_targets(targets.to(device), n, width, height)
        assigned = self.assigner(cls_logits.detach().sigmoid(), pred_xyxy.detach(), points, labels, gt_boxes, valid)
        weights = frame_weights(n, self.num_frames, self.cfg, device)  # N
        total_score = self.mean_over_processes((assigned.scores.sum((1, 2)) * weights).sum()).clamp(min=1.0)
        bce = nn.functional.binary_cross_entropy_with_logits(cls_logits, assigned.scores, reduction="none")
        lcls = (bce.sum((1, 2)) * weights).sum() / total_score
        fg = assigned.foreground
        point_weight = (assigned.scores.sum(-1) * weights[:, None])[fg]  # F
        target = assigned.boxes_xyxy[fg]
        ciou = complete_iou(xyxy_to_cxcywh(pred_xyxy[fg]), xyxy_to_cxcywh(target))
        lbox = ((1.0 - ciou) * point_weight).sum() / total_score
        fg_points, fg_strides = points.expand(n, -1, -1)[fg], strides.expand(n, -1, -1)[fg]
        distances = torch.cat((fg_points - target[:, :2], target[:, 2:] - fg_points), -1) / fg_strides
        dfl = distribution_focal_loss(box_logits[fg].view(-1, 4, DFL_BINS), distances.clamp(0, DFL_BINS - 1.01))
        ldfl = (dfl.mean(-1) * point_weight).sum() / total_score
        gains = self.cfg.anchor_free
        parts = torch.stack((lbox * gains.box, lcls * gains.cls, ldfl * gains.dfl))
        return parts.sum() * (n // self.num_frames), parts.detach()
