"""A second look at each detection: the verifier on crops of the source frames.

The detector sees a frame shrunk to its input size (a 640x512 visible frame at 320 px is halved),
so a distant drone and a bird are a few pixels alike. The verifier (`models.verifier`) looks again
at each detection in the frames' own pixels: the same square window around the box, cut from the
T frames of the clip that ends at the scored frame, resized to `size` x `size`, and scores how
drone-like it is. The detection's score becomes `score * p ** power` (`fuse_scores`): the
verifier can lower a score, never raise it, so it removes false alarms without adding any above a
threshold.

Crops: a square of side `max(context * longer box side, min_side)` source pixels centred on the
box (pixels past the border are black), resized with bilinear filtering (`cv2.warpAffine`).
`verify` rescores the `top` best detections of a frame and drops the rest.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch

from ..models.verifier import ClipVerifier, VerifierConfig
from .postprocess import Detections


def crop_windows(frames: Sequence[np.ndarray], boxes_xyxy: np.ndarray, cfg: VerifierConfig) -> np.ndarray:
    """Crops of `boxes_xyxy` out of every frame of one clip.

    Args:
        frames: The T' clip frames, oldest first, each (H, W, 3) BGR or (H, W) grey uint8 at the
            resolution the boxes are in; fewer than `cfg.num_frames` repeat the oldest one, as
            `clip_indices` does at a video's start.
        boxes_xyxy: Array[N, 4] boxes in those frames' pixels.

    Returns:
        Array[N, T, size, size, 3] uint8 BGR crops.
    """
    frames = list(frames)[-cfg.num_frames:]
    frames = [frames[0]] * (cfg.num_frames - len(frames)) + frames
    frames = [np.repeat(f[:, :, None], 3, axis=2) if f.ndim == 2 else f for f in frames]
    out = np.zeros((len(boxes_xyxy), cfg.num_frames, cfg.size, cfg.size, 3), np.uint8)
    for n, (x1, y1, x2, y2) in enumerate(np.asarray(boxes_xyxy, np.float64)):
        side = max(cfg.context * max(x2 - x1, y2 - y1), cfg.min_side)
        scale = cfg.size / side
        shift = (cfg.size / 2 - scale * (x1 + x2) / 2, cfg.size / 2 - scale * (y1 + y2) / 2)
        warp = np.array([[scale, 0.0, shift[0]], [0.0, scale, shift[1]]])
        for t, frame in enumerate(frames):
            out[n, t] = cv2.warpAffine(frame, warp, (cfg.size, cfg.size), flags=cv2.INTER_LINEAR,
                                       borderMode=cv2.BORDER_CONSTANT)
    return out



def at_source_size(frame: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`frame` resized to (height, width) `size` if it is not that size (a frame of a shrunk cache,
    so that boxes in source pixels crop the right place, with the detail the cache kept)."""
    if frame.shape[:2] == tuple(size):
        return frame
    return cv2.resize(frame, (size[1], size[0]), interpolation=cv2.INTER_LINEAR)



def box_log_sides(boxes_xyxy: np.ndarray) -> np.ndarray:
    """Array[N] float32: log2 of each box's longer side in source pixels (the verifier's size cue)."""
    boxes = np.asarray(boxes_xyxy, np.float32).reshape(-1, 4)
    return np.log2(np.maximum(np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]), 1.0))



def crops_to_tensor(crops: np.ndarray) -> torch.Tensor:
    """Array[N, T, S, S, 3] uint8 BGR -> Tensor[N, T, 3, S, S] float RGB in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(crops[..., ::-1])).permute(0, 1, 4, 2, 3).float().div_(255.0)



@torch.inference_mode()
def crop_probabilities(model: ClipVerifier, crops: np.ndarray, boxes_xyxy: np.ndarray) -> np.ndarray:
    """Array[N] float32: the verifier's drone probability of crop clips Array[N, T, S, S, 3] (uint8 BGR)
    of boxes Array[N, 4] (source pixels)."""
    if not len(boxes_xyxy):
        return np.zeros(0, np.float32)
    device = next(model.parameters()).device
    sides = torch.from_numpy(box_log_sides(boxes_xyxy)).to(device)
    return torch.sigmoid(model.eval()(crops_to_tensor(crops).to(device), sides)).float().cpu().numpy()



def drone_probabilities(model: ClipVerifier, frames: Sequence[np.ndarray], boxes_xyxy: np.ndarray) -> np.ndarray:
    """Array[N] float32: the verifier's probability that each box of the clip's last frame is a drone."""
    if not len(boxes_xyxy):
        return np.zeros(0, np.float32)
    return crop_probabilities(model, crop_windows(frames, boxes_xyxy, model.cfg), boxes_xyxy)



def fuse_scores(scores: np.ndarray, probabilities: np.ndarray, power: float) -> np.ndarray:
    """Array[N] float32: `scores * probabilities ** power` (never above `scores`)."""
    if power < 0:
        raise ValueError(f"power must be >= 0, got {power}")
    return (scores * np.power(probabilities, power)).astype(np.float32)



def verify(model: ClipVerifier, frames: Sequence[np.ndarray], detections: Detections, conf: float,
           top: int = 20) -> Detections:
    """Rescore the detections of a clip's last frame with the verifier.

    Args:
        model: The verifier.
        frames: The clip's frames, oldest first, at the resolution of the detections' boxes.
        detections: The detector's detections of the last frame (those under `conf` are dropped).
        conf: Keep fused scores of at least this.
        top: Rescore this many detections with the best detector scores; the rest are dropped.

    Returns:
        `Detections` with fused scores >= conf, best first.
    """
    return verify_clips(model, [frames], [detections], conf, top)[0]



def verify_clips(model: ClipVerifier, clips: Sequence[Sequence[np.ndarray]], detections: Sequence[Detections],
                 conf: float, top: int = 20) -> list[Detections]:
    """`verify` for the last frames of several clips, with all their crops in one verifier batch."""
    chosen = []
    for det in detections:
        best = np.argsort(-det.scores, kind="stable")[:top]
        chosen.append(best[det.scores[best] >= conf])
    boxes = [det.boxes_xyxy[best] for det, best in zip(detections, chosen, strict=True)]
    crops = [crop_windows(frames, b, model.cfg) for frames, b in zip(clips, boxes, strict=True) if len(b)]
    probabilities = crop_probabilities(model, np.concatenate(crops), np.concatenate(boxes)) if crops \
        else np.zeros(0, np.float32)
    results, start = [], 0
    for det, best in zip(detections, chosen, strict=True):
        p = probabilities[start:start + len(best)]
        start += len(best)
        fused = fuse_scores(det.scores[best], p, model.cfg.power)
        order = np.argsort(-fused, kind="stable")
        order = order[fused[order] >= conf]
        results.append(Detections(det.boxes_xyxy[best][order], fused[order], det.classes[best][order]))
    return results
