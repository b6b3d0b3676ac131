"""A warning for frames much larger than the network input: their drones shrink below what the
detector can see (the shipped detector finds nothing in a 1920x1080 frame at 320 px)."""

from __future__ import annotations

#: Frames whose longer side is more than this times the input's get the warning.
MAX_SHRINK = 2.0


def scale_warning(frame_size: tuple[int, int], img_size: int | None, name: str) -> str | None:
    """The one-line warning for `name`'s (height, width) frames at an input of `img_size` pixels on the
    longer side, or None when they shrink at most `MAX_SHRINK` times (or run at their own size)."""
    if img_size is None:
        return None
    height, width = frame_size
    shrink = max(height, width) / img_size
    if shrink <= MAX_SHRINK:
        return None
    native = -(-max(height, width) // 32) * 32
    return (f"WARNING {name}: {width}x{height} frames are shrunk {shrink:.1f}x to the {img_size} px input, so their "
            f"drones shrink {shrink:.1f}x as well and small ones vanish (often no detection at all); see them in "
            f"tiles at the scale the weights were trained at with --tile-scale (1: each input pixel a frame pixel; "
            f"slower), crop the frames to the region of interest, or run whole at --img {native}")
