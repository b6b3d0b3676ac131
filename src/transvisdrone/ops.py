"""Box conversions, YOLO decoding (anchor-based and anchor-free) and NMS (torchvision.ops where it can)."""

from __future__ import annotations

import math

import torch
import torchvision


def cxcywh_to_xyxy(boxes_cxcywh: torch.Tensor) -> torch.Tensor:
    """Tensor[..., 4] centre/size -> corners, same units."""
    return torchvision.ops.box_convert(boxes_cxcywh, "cxcywh", "xyxy")


def xyxy_to_cxcywh(boxes_xyxy: torch.Tensor) -> torch.Tensor:
    """Tensor[..., 4] corners -> centre/size, same units."""
    return torchvision.ops.box_convert(boxes_xyxy, "xyxy", "cxcywh")


def box_iou(boxes1_xyxy: torch.Tensor, boxes2_xyxy: torch.Tensor) -> torch.Tensor:
    """Pairwise IoU, Tensor[N, 4] x Tensor[M, 4] -> Tensor[N, M]."""
    return torchvision.ops.box_iou(boxes1_xyxy, boxes2_xyxy)


def make_grid(height: int, width: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """Cell corner coordinates minus 0.5 (YOLOv5 v6.1+ convention): Tensor[1, 1, H, W, 2] as (x, y)."""
    ys, xs = torch.meshgrid(torch.arange(height, device=device, dtype=dtype),
                            torch.arange(width, device=device, dtype=dtype), indexing="ij")
    return torch.stack((xs, ys), dim=-1)[None, None] - 0.5


def decode_level(raw: torch.Tensor, anchors: torch.Tensor, stride: int) -> torch.Tensor:
    """Decode one level of raw head output to YOLOv5's inference layout.

    Args:
        raw: Tensor[N, A, H, W, 5 + C] raw logits/offsets.
        anchors: Tensor[A, 2] anchor (w, h) in input pixels.
        stride: The level's stride in input pixels.

    Returns:
        Tensor[N, A*H*W, 5 + C] float32: `[cx, cy, w, h]` in input pixels, then sigmoid objectness
        and class probabilities. fp16/bf16 outputs are decoded in fp32: in fp16 a pixel coordinate
        above 1024 is a multiple of 1 px, and torchvision's NMS has no bf16 kernel (nor fp16 on CPU).
    """
    n, a, h, w, no = raw.shape
    y = raw.float().sigmoid()
    grid = make_grid(h, w, raw.device, y.dtype)
    xy = (y[..., 0:2] * 2 + grid) * stride
    wh = (y[..., 2:4] * 2) ** 2 * anchors.to(y.dtype).view(1, a, 1, 1, 2)
    return torch.cat((xy, wh, y[..., 4:]), dim=-1).view(n, a * h * w, no)


def decode(raw_levels: list[torch.Tensor], anchors: torch.Tensor, strides: tuple[int, ...]) -> torch.Tensor:
    """Decode all levels: per level Tensor[N, A, H_l, W_l, 5 + C] -> Tensor[N, sum(A*H_l*W_l), 5 + C]."""
    return torch.cat([decode_level(r, anchors[i], s) for i, (r, s) in enumerate(zip(raw_levels, strides,
                                                                                     strict=True))], dim=1)


#: Bins of the anchor-free head's distribution over each box side's distance (GFL, Li et al. 2020,
#: Sec. 3.3): distances 0 .. DFL_BINS - 1 in units of the level's stride.
DFL_BINS = 16


def anchor_points(height: int, width: int, stride: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """Cell centres of one level, row-major: Tensor[H*W, 2] as (x, y) in input pixels."""
    ys, xs = torch.meshgrid(torch.arange(height, device=device, dtype=dtype),
                            torch.arange(width, device=device, dtype=dtype), indexing="ij")
    return (torch.stack((xs, ys), dim=-1).view(-1, 2) + 0.5) * stride


def dfl_distances(logits: torch.Tensor) -> torch.Tensor:
    """Expected side distances of the bin distributions (GFL's integral): Tensor[..., 4 * DFL_BINS] logits
    of (left, top, right, bottom) -> Tensor[..., 4] in bins (stride units)."""
    probs = logits.unflatten(-1, (4, DFL_BINS)).softmax(-1)
    return probs @ torch.arange(DFL_BINS, device=logits.device, dtype=probs.dtype)


def distances_to_xyxy(points: torch.Tensor, distances: torch.Tensor) -> torch.Tensor:
    """Boxes from points Tensor[P, 2] and their (left, top, right, bottom) distances Tensor[..., P, 4],
    same units: Tensor[..., P, 4] as x1, y1, x2, y2."""
    left_top, right_bottom = distances.split(2, dim=-1)
    return torch.cat((points - left_top, points + right_bottom), dim=-1)


def decode_anchor_free_level(raw: torch.Tensor, stride: int) -> torch.Tensor:
    """Decode one level of the anchor-free head into the layout `decode_level` gives.

    Args:
        raw: Tensor[N, 1, H, W, 4 * DFL_BINS + C]: per cell the bin logits of the left, top, right
            and bottom distances from the cell centre, then the class logits.
        stride: The level's stride in input pixels.

    Returns:
        Tensor[N, H*W, 5 + C] float32: `[cx, cy, w, h]` in input pixels, an objectness of 1 (the
        class probabilities are the scores) and the sigmoid class probabilities.
    """
    n, _, h, w, k = raw.shape
    y = raw.float().view(n, h * w, k)
    points = anchor_points(h, w, stride, raw.device, y.dtype)
    boxes = xyxy_to_cxcywh(distances_to_xyxy(points, dfl_distances(y[..., :4 * DFL_BINS]) * stride))
    return torch.cat((boxes, torch.ones_like(boxes[..., :1]), y[..., 4 * DFL_BINS:].sigmoid()), dim=-1)


def decode_anchor_free(raw_levels: list[torch.Tensor], strides: tuple[int, ...]) -> torch.Tensor:
    """Decode all levels: per level Tensor[N, 1, H_l, W_l, 4 * DFL_BINS + C] -> Tensor[N, sum(H_l*W_l), 5 + C]."""
    return torch.cat([decode_anchor_free_level(r, s) for r, s in zip(raw_levels, strides, strict=True)], dim=1)


def non_max_suppression(predictions: torch.Tensor, conf_threshold: float = 0.25, iou_threshold: float = 0.45,
                        max_detections: int = 300, max_candidates: int = 30000) -> list[torch.Tensor]:
    """Confidence filter and class-aware NMS per image (one label per box, as YOLOv5's default).

    Args:
        predictions: Tensor[N, P, 5 + C] decoded predictions (`decode`), boxes cx,cy,w,h pixels.
        conf_threshold: Minimum objectness x class probability.
        iou_threshold: IoU above which a lower-scored box of the same class is suppressed.
        max_detections: Detections kept per image, best first.
        max_candidates: Boxes passed to NMS at most, best first.

    Returns:
        Per image, Tensor[D, 6]: `x1, y1, x2, y2, score, class` in input pixels.
    """
    results = []
    for pred in predictions:
        pred = pred[pred[:, 4] > conf_threshold]
        scores_all = pred[:, 5:] * pred[:, 4:5]  # obj x cls
        scores, classes = scores_all.max(dim=1)
        keep = scores > conf_threshold
        pred, scores, classes = pred[keep], scores[keep], classes[keep]
        if pred.shape[0] > max_candidates:
            top = scores.topk(max_candidates).indices
            pred, scores, classes = pred[top], scores[top], classes[top]
        boxes = cxcywh_to_xyxy(pred[:, :4])
        kept = torchvision.ops.batched_nms(boxes, scores, classes, iou_threshold)[:max_detections]
        results.append(torch.cat((boxes[kept], scores[kept, None], classes[kept, None].to(boxes.dtype)), dim=1))
    return results


def complete_iou(boxes1_cxcywh: torch.Tensor, boxes2_cxcywh: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Element-wise CIoU of Tensor[N, 4] pairs (Zheng et al. 2020), with YOLOv5's `eps` guards.

    torchvision's `complete_box_iou_loss` divides by the predicted height unguarded, which turns
    a collapsed predicted box into NaN; here heights get `eps` as in YOLOv5.
    """
    (x1, y1, w1, h1), (x2, y2, w2, h2) = boxes1_cxcywh.unbind(-1), boxes2_cxcywh.unbind(-1)
    h1, h2 = h1 + eps, h2 + eps
    inter = ((torch.min(x1 + w1 / 2, x2 + w2 / 2) - torch.max(x1 - w1 / 2, x2 - w2 / 2)).clamp(0)
             * (torch.min(y1 + h1 / 2, y2 + h2 / 2) - torch.max(y1 - h1 / 2, y2 - h2 / 2)).clamp(0))
    iou = inter / (w1 * h1 + w2 * h2 - inter + eps)
    cw = torch.max(x1 + w1 / 2, x2 + w2 / 2) - torch.min(x1 - w1 / 2, x2 - w2 / 2)  # enclosing box
    ch = torch.max(y1 + h1 / 2, y2 + h2 / 2) - torch.min(y1 - h1 / 2, y2 - h2 / 2)
    rho2 = (x2 - x1) ** 2 + (y2 - y1) ** 2  # squared centre distance
    v = (4 / math.pi**2) * (torch.atan(w2 / h2) - torch.atan(w1 / h1)) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / (cw**2 + ch**2 + eps) + v * alpha)
