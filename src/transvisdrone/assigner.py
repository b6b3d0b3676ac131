"""Task-aligned assignment of targets to anchor points (TOOD, Feng et al. 2021, Sec. 3.2).

For target g and point p the alignment metric is t = s^alpha * IoU^beta, with s the predicted
probability of g's class at p and IoU that of p's predicted box with g. Each target takes as
positives the `topk` points with the largest t among those whose centre lies inside its box; a
point claimed by several targets goes to the one its predicted box overlaps most. Classification
targets are the normalised metric: t scaled per target so that its largest value equals the
largest IoU among that target's positives.

A box too small to hold any point centre would get no positive at all (tiny drones between the
cells of the finest level); it takes the point nearest its centre as its only candidate instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .ops import box_iou


@dataclass
class Assignment:
    """What each point of each image is trained towards.

    Attributes:
        boxes_xyxy: Tensor[N, P, 4] the assigned target's box, input pixels (zeros on background).
        scores: Tensor[N, P, C] normalised alignment metric at the assigned class, 0 elsewhere.
        foreground: Tensor[N, P] bool, points with a target.
    """

    boxes_xyxy: torch.Tensor
    scores: torch.Tensor
    foreground: torch.Tensor


class TaskAlignedAssigner:
    """Callable assigning padded targets to points; see the module docstring.

    Args:
        topk: Positives per target at most (TOOD: 13; 10 here, as in later YOLO heads).
        alpha, beta: Exponents of the classification score and the IoU in the metric.
        eps: Guards the normalisation and the inside-the-box test.
    """

    def __init__(self, topk: int = 10, alpha: float = 0.5, beta: float = 6.0, eps: float = 1e-9) -> None:
        self.topk, self.alpha, self.beta, self.eps = topk, alpha, beta, eps

    @torch.no_grad()
    def __call__(self, pred_scores: torch.Tensor, pred_boxes_xyxy: torch.Tensor, points: torch.Tensor,
                 gt_labels: torch.Tensor, gt_boxes_xyxy: torch.Tensor, gt_valid: torch.Tensor) -> Assignment:
        """Assign the targets of N images to their P points.

        Args:
            pred_scores: Tensor[N, P, C] class probabilities.
            pred_boxes_xyxy: Tensor[N, P, 4] predicted boxes, input pixels.
            points: Tensor[P, 2] point centres (x, y), input pixels.
            gt_labels: Tensor[N, M] class index per target (M: most targets of any image).
            gt_boxes_xyxy: Tensor[N, M, 4] target boxes, input pixels.
            gt_valid: Tensor[N, M] bool, false on padding.
        """
        n, p, c = pred_scores.shape
        if gt_labels.shape[1] == 0:
            return Assignment(pred_boxes_xyxy.new_zeros(n, p, 4), pred_scores.new_zeros(n, p, c),
                              torch.zeros(n, p, dtype=torch.bool, device=pred_scores.device))
        candidates = self.candidates(points, gt_boxes_xyxy, gt_valid)  # N,M,P
        iou = torch.stack([box_iou(g, b) for g, b in zip(gt_boxes_xyxy, pred_boxes_xyxy, strict=True)])
        iou = iou.nan_to_num(0.0).clamp(0)  # N,M,P; 0/0 for a padding target and a collapsed box
        labels = gt_labels.long()
        score = pred_scores.transpose(1, 2).gather(1, labels[..., None].expand(-1, -1, p))  # N,M,P
        metric = torch.where(candidates, score.pow(self.alpha) * iou.pow(self.beta), 0.0)
        positive = self.top_points(metric, candidates)
        positive = self.resolve_claims(positive, iou)
        return self.targets(positive, metric, iou, labels, gt_boxes_xyxy, c)

    def candidates(self, points: torch.Tensor, gt_boxes_xyxy: torch.Tensor, gt_valid: torch.Tensor) -> torch.Tensor:
        """Tensor[N, M, P] bool: points inside each valid target's box (or nearest its centre, see above)."""
        left_top = points[None, None] - gt_boxes_xyxy[..., None, :2]  # N,M,P,2
        right_bottom = gt_boxes_xyxy[..., None, 2:] - points[None, None]
        inside = torch.cat((left_top, right_bottom), -1).amin(-1) > self.eps
        centres = (gt_boxes_xyxy[..., :2] + gt_boxes_xyxy[..., 2:]) / 2  # N,M,2
        nearest = (centres[..., None, :] - points[None, None]).square().sum(-1).argmin(-1)  # N,M
        empty = ~inside.any(-1)
        inside[empty.nonzero(as_tuple=True) + (nearest[empty],)] = True
        return inside & gt_valid[..., None]

    def top_points(self, metric: torch.Tensor, candidates: torch.Tensor) -> torch.Tensor:
        """Tensor[N, M, P] bool: each target's `topk` candidates of largest metric."""
        ranked = torch.where(candidates, metric, -1.0)  # a candidate outranks every other point, even at t = 0
        top = ranked.topk(min(self.topk, metric.shape[-1]), dim=-1).indices
        chosen = torch.zeros_like(candidates).scatter_(-1, top, True)
        return chosen & candidates

    @staticmethod
    def resolve_claims(positive: torch.Tensor, iou: torch.Tensor) -> torch.Tensor:
        """Tensor[N, M, P] bool with each point claimed by one target at most: the highest IoU among its claimants."""
        contested = positive.sum(1, keepdim=True) > 1  # N,1,P
        best = torch.where(positive, iou, -1.0).argmax(1, keepdim=True)  # N,1,P
        winner = torch.zeros_like(positive).scatter_(1, best, True)
        return torch.where(contested, winner, positive)

    def targets(self, positive: torch.Tensor, metric: torch.Tensor, iou: torch.Tensor, labels: torch.Tensor,
                gt_boxes_xyxy: torch.Tensor, num_classes: int) -> Assignment:
        """Per point the assigned box and the normalised metric at its class."""
        metric, iou = metric * positive, iou * positive
        scale = iou.amax(-1, keepdim=True) / (metric.amax(-1, keepdim=True) + self.eps)  # N,M,1
        aligned = (metric * scale).amax(1)  # N,P: one target per point at most
        index = positive.float().argmax(1)  # N,P
        boxes = gt_boxes_xyxy.gather(1, index[..., None].expand(-1, -1, 4))
        classes = labels.gather(1, index)
        foreground = positive.any(1)
        scores = torch.nn.functional.one_hot(classes, num_classes).to(metric.dtype) * (aligned * foreground)[..., None]
        return Assignment(boxes * foreground[..., None], scores, foreground)
