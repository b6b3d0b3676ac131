"""Horizontal-flip test-time augmentation (`--augment`): each frame and its mirror image run through
the network side by side (the mirror images as streams of their own, with their own clips), the
mirror's raw head outputs are mirrored back, and the two are averaged before decoding and NMS.
Twice the compute of a plain pass.

Mirroring raw outputs: a level of W cells decodes the box centre of cell column j as
`cx = (2 * sigmoid(tx) + j - 0.5) * stride` (`ops.decode_level`). In the mirror image that point
lies at `W * stride - cx`, in column `W - 1 - j`, and since `sigmoid(-t) = 1 - sigmoid(t)` it
decodes there exactly when the offset is `-tx`. Width, height, objectness and class outputs do not
change, and the anchor of a cell is the same in both images.
"""

from __future__ import annotations

import torch


def with_mirrors(frames: torch.Tensor) -> torch.Tensor:
    """Tensor[N, 3, H, W] -> Tensor[2N, 3, H, W]: the frames, then their mirror images."""
    return torch.cat([frames, frames.flip(-1)])


def mirror_raw(raw: torch.Tensor) -> torch.Tensor:
    """Raw head output of a mirror image, Tensor[N, A, H, W, 5 + C] -> that of the image itself."""
    mirrored = raw.flip(3)
    mirrored[..., 0] = -mirrored[..., 0]
    return mirrored


def merge_mirrors(raw_levels: list[torch.Tensor]) -> list[torch.Tensor]:
    """Per level Tensor[2N, A, H, W, 5 + C] (N images, then their N mirror images, as
    `with_mirrors` orders them) -> per level Tensor[N, A, H, W, 5 + C], the mean of the two views."""
    merged = []
    for raw in raw_levels:
        plain, mirror = raw.chunk(2)
        merged.append((plain + mirror_raw(mirror)) / 2)
    return merged
