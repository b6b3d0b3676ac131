"""Horizontal-flip test-time augmentation (`--augment`): each frame and its mirror image run through
the network side by side (the mirror images as streams of their own, with their own clips), the
mirror's raw head outputs are mirrored back, and the two are averaged before decoding and NMS.
Twice the compute of a plain pass.

Mirroring raw outputs of the YOLOv5 head: a level of W cells decodes the box centre of cell column j
as `cx = (2 * sigmoid(tx) + j - 0.5) * stride` (`ops.decode_level`). In the mirror image that point
lies at `W * stride - cx`, in column `W - 1 - j`, and since `sigmoid(-t) = 1 - sigmoid(t)` it
decodes there exactly when the offset is `-tx`. Width, height, objectness and class outputs do not
change, and the anchor of a cell is the same in both images.

The anchor-free head's cell j has its centre at `(j + 0.5) * stride`, which the mirror image puts
in column `W - 1 - j`; there a box's left distance is the image's right one, so mirroring swaps
the left and right distributions (`ops.decode_anchor_free_level`).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from ..ops import DFL_BINS


def with_mirrors(frames: torch.Tensor) -> torch.Tensor:
    """Tensor[N, 3, H, W] -> Tensor[2N, 3, H, W]: the frames, then their mirror images."""
    return torch.cat([frames, frames.flip(-1)])


def mirror_raw(raw: torch.Tensor) -> torch.Tensor:
    """Raw YOLOv5 head output of a mirror image, Tensor[N, A, H, W, 5 + C] -> that of the image itself."""
    mirrored = raw.flip(3)
    mirrored[..., 0] = -mirrored[..., 0]
    return mirrored


def mirror_anchor_free_raw(raw: torch.Tensor) -> torch.Tensor:
    """Raw anchor-free head output of a mirror image, Tensor[N, 1, H, W, 4 * DFL_BINS + C] -> that of
    the image itself: columns reversed, left and right distance bins swapped."""
    left, top, right, bottom, classes = raw.flip(3).split((DFL_BINS,) * 4 + (raw.shape[-1] - 4 * DFL_BINS,), -1)
    return torch.cat((right, top, left, bottom, classes), dim=-1)


def merge_mirrors(raw_levels: list[torch.Tensor], mirror: Callable[[torch.Tensor], torch.Tensor]
                  ) -> list[torch.Tensor]:
    """Per level Tensor[2N, A, H, W, K] (N images, then their N mirror images, as `with_mirrors`
    orders them) -> per level Tensor[N, A, H, W, K], the mean of the two views; `mirror` maps the
    head's raw output of a mirror image to that of the image (`mirror_raw`, `mirror_anchor_free_raw`)."""
    merged = []
    for raw in raw_levels:
        plain, mirrored = raw.chunk(2)
        merged.append((plain + mirror(mirrored)) / 2)
    return merged
