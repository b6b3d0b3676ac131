"""The pixel scale a video is seen at by default: the scale the weights were trained at for its kind of
camera (`weights.setup.InferenceSetup.scales`), the kind told by its first frame (grey: thermal; colour:
visible), so that drones appear at the size the detector learnt them at whatever the frame's size.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..weights.setup import InferenceSetup
from .tiles import check_tile_scale

if TYPE_CHECKING:
    from ..data.video import Video

#: `tile_scale` value: the weights' recorded scale for the video's kind of camera.
AUTO = "auto"
#: A frame whose channels differ by less than this on average (grey levels, 0-255) is grey. Decoded grey
#: video (thermal) differs by 0; the least colourful of 200 visible videos by 4.
GREY_SPREAD = 2.0

TileScale = float | str | None


def frame_kind(frame: np.ndarray) -> str:
    """`grey` or `colour`: a (H, W) frame, or a (H, W, 3) one whose channels nearly agree, is grey."""
    if frame.ndim == 2:
        return "grey"
    small = cv2.resize(frame, (64, 64), interpolation=cv2.INTER_AREA).astype(np.int16)
    return "grey" if float((small.max(2) - small.min(2)).mean()) < GREY_SPREAD else "colour"


def tile_option(tile_scale: TileScale, img_size: int | None) -> TileScale:
    """`tile_scale` checked (None, `AUTO` or a positive number; else ConfigError), and None for `AUTO`
    when an input size is asked for (`--img`): an asked-for size runs every frame whole at it."""
    if tile_scale is not None and tile_scale != AUTO:
        check_tile_scale(tile_scale)  # type: ignore[arg-type]
    return None if tile_scale == AUTO and img_size is not None else tile_scale


def choose_tile_scale(tile_scale: TileScale, setup: InferenceSetup, frame: np.ndarray) -> float | None:
    """The scale to tile a video at, from its first frame.

    Args:
        tile_scale: A number (that scale), None (no tiling) or `AUTO`.
        setup: The weights' inference setup.
        frame: The video's first frame.

    Returns:
        Source pixels per input pixel, or None: every frame whole at the input size (no tiling, also for
        `AUTO` with weights that record no scales or run each frame at its own size).
    """
    if tile_scale != AUTO:
        return tile_scale  # type: ignore[return-value]
    if setup.native_resolution:
        return None
    return setup.scale_for(frame_kind(frame))


def trained_scales(videos: Sequence[Video], img_size: int, native_windows: bool) -> dict[str, float] | None:
    """The scales training saw each kind of camera at (`InferenceSetup.scales`): per kind, the median over
    its videos of source pixels per input pixel (the longer side over `img_size`; 1 for native windows,
    which keep every frame at its own scale). None without videos."""
    by_kind: dict[str, list[float]] = {}
    for video in videos:
        scale = 1.0 if native_windows else max(video.frame_size) / img_size
        by_kind.setdefault(frame_kind(video.frame(0)), []).append(scale)
    return {kind: round(float(np.median(s)), 3) for kind, s in sorted(by_kind.items())} or None
