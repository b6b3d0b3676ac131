"""Many videos as one `detect` source: a folder of video files, or a glob matching video files.

A folder or glob that holds images is a frame sequence (`stream.sources.open_source`); one that holds
video files and no image is a list of videos, each detected as a source of its own (one output each).
"""

from __future__ import annotations

import glob
from pathlib import Path

import cv2

from ..data.readers import IMAGE_SUFFIXES, VIDEO_SUFFIXES
from ..errors import DataError

__all__ = ["frame_count", "video_files"]


def video_files(source: str) -> list[Path] | None:
    """The video files `source` names, sorted by path, when it is a folder or glob of videos (and no
    image); None for any other source (one video, frames, a camera, a URL).

    Raises:
        DataError: Two of the videos share a name (their outputs, `<out>/<name>.<suffix>`, would collide).
    """
    path = Path(source)
    if path.is_dir():
        files = [p for p in path.iterdir() if p.is_file()]
    elif "://" not in source and not path.exists() and any(ch in source for ch in "*?["):
        files = [Path(p) for p in glob.glob(source, recursive=True) if Path(p).is_file()]
    else:
        return None
    suffixes = {p.suffix.lower() for p in files}
    if not suffixes & set(VIDEO_SUFFIXES) or suffixes & set(IMAGE_SUFFIXES):
        return None
    videos = sorted(p for p in files if p.suffix.lower() in VIDEO_SUFFIXES)
    names: dict[str, Path] = {}
    for video in videos:
        if video.stem in names:
            raise DataError(f"{source}: {names[video.stem]} and {video} share the name {video.stem!r}, and so "
                            f"their outputs; detect them into separate --out folders")
        names[video.stem] = video
    return videos


def frame_count(video: Path) -> int:
    """The frames the container of `video` declares (0 when it does not say)."""
    capture = cv2.VideoCapture(str(video))
    try:
        return max(int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
    finally:
        capture.release()
