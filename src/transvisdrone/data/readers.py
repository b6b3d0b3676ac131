"""Frame readers with random access by 0-based frame index: video files (OpenCV) and image sequences.

Every reader returns frames as Array[H, W, 3] uint8 BGR; grey sources are repeated to 3 channels.
Readers open files lazily and drop open handles when pickled, so they can be sent to DataLoader
worker processes.
"""

from __future__ import annotations

import re
from collections import OrderedDict
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from ..errors import DataError
from .cache import CacheMeta, ensure_cache, open_capture, open_frames

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".wmv")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
_NUMBER = re.compile(r"(\d+)")


class FrameReader(Protocol):
    """What `Video` needs from a source of frames."""

    name: str

    @property
    def num_frames(self) -> int: ...

    @property
    def frame_size(self) -> tuple[int, int]: ...

    @property
    def stored_size(self) -> tuple[int, int]:
        """(height, width) of the frames `frame()` returns: `frame_size`, or smaller from a shrunk cache."""
        ...

    @property
    def fps(self) -> float: ...

    def frame(self, index: int) -> np.ndarray: ...


def _check_index(name: str, index: int, num_frames: int) -> None:
    if not 0 <= index < num_frames:
        raise DataError(f"{name}: frame {index} is beyond the video ({num_frames} frames, 0-based)")


def _to_bgr(frame: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 or frame.shape[2] == 1 else frame


class VideoFileReader:
    """A video file. With `cache_dir` frames come from the decoded-frame cache (built on first use);
    without it they are decoded forward on demand, keeping the most recent frames in memory, which
    serves sequential walks (evaluation, streaming) well and random access poorly.

    With `cache_max_side` the cache holds frames shrunk to that longer side: `frame()` then returns
    frames smaller than `frame_size`, which stays the source's size (the pixel space of the labels).
    """

    def __init__(self, path: str | Path, cache_dir: str | Path | None = None, recent: int = 64,
                 cache_max_side: int | None = None) -> None:
        self.path = Path(path)
        self.name = self.path.stem
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.cache_max_side = cache_max_side
        self.recent = recent
        self._meta: CacheMeta | None = None
        self._frames_file: Path | None = None
        self._memmap: np.memmap | None = None
        self._cap: cv2.VideoCapture | None = None
        self._next = 0  # index of the frame the open capture decodes next
        self._recent: OrderedDict[int, np.ndarray] = OrderedDict()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.update(_memmap=None, _cap=None, _next=0, _recent=OrderedDict())
        return state

    def _info(self) -> CacheMeta:
        if self._meta is None:
            if self.cache_dir is not None:
                self._meta, self._frames_file = ensure_cache(self.path, self.cache_dir, self.cache_max_side)
            else:
                self._meta = self._scan()
        return self._meta

    def _scan(self) -> CacheMeta:
        """Count frames by decoding (container frame counts are not exact)."""
        cap = open_capture(self.path)
        fps = float(cap.get(cv2.CAP_PROP_FPS)) or 30.0
        ok, first = cap.read()
        if not ok:
            raise DataError(f"{self.path}: no frame could be decoded (corrupt or truncated video)")
        count = 1
        while cap.grab():
            count += 1
        cap.release()
        stat = self.path.stat()
        h, w = first.shape[:2]
        return CacheMeta(str(self.path), stat.st_size, stat.st_mtime_ns, count, h, w, 3, fps, h, w)

    @property
    def num_frames(self) -> int:
        return self._info().num_frames

    @property
    def frame_size(self) -> tuple[int, int]:
        meta = self._info()
        return meta.height, meta.width

    @property
    def fps(self) -> float:
        return self._info().fps

    @property
    def stored_size(self) -> tuple[int, int]:
        """(height, width) of the frames `frame()` returns (smaller than `frame_size` with `cache_max_side`)."""
        meta = self._info()
        return meta.stored_height, meta.stored_width

    def frame(self, index: int) -> np.ndarray:
        """Frame `index` as Array[H, W, 3] uint8 BGR, of `stored_size`."""
        meta = self._info()
        _check_index(str(self.path), index, meta.num_frames)
        if self._frames_file is not None:
            if self._memmap is None:
                self._memmap = open_frames(meta, self._frames_file)
            return _to_bgr(np.array(self._memmap[index]))
        return self._decode_forward(index)

    def _decode_forward(self, index: int) -> np.ndarray:
        if index in self._recent:
            self._recent.move_to_end(index)
            return self._recent[index].copy()
        if self._cap is None or index < self._next:
            if self._cap is not None:
                self._cap.release()
            self._cap, self._next = open_capture(self.path), 0
        while self._next < index:
            if not self._cap.grab():
                raise DataError(f"{self.path}: decoding stopped at frame {self._next} (truncated video?)")
            self._next += 1
        ok, frame = self._cap.read()
        if not ok:
            raise DataError(f"{self.path}: cannot decode frame {index} (truncated video?)")
        self._next += 1
        self._recent[index] = frame
        if len(self._recent) > self.recent:
            self._recent.popitem(last=False)
        return frame.copy()

    def release(self) -> None:
        """Close the decoder and drop the recent frames and the cache mapping (an evaluation of many
        videos holds every reader: without this each kept up to `recent` full-size frames)."""
        if self._cap is not None:
            self._cap.release()
        self._cap, self._next, self._memmap = None, 0, None
        self._recent.clear()


def has_frame_number(path: Path) -> bool:
    """Whether an image file name holds a frame number (a run of digits)."""
    return _NUMBER.search(path.stem) is not None


def frame_number(path: Path) -> int:
    """The frame number in an image file name: its last run of digits (`Clip_003_00042.png` -> 42)."""
    numbers = _NUMBER.findall(path.stem)
    if not numbers:
        raise DataError(f"{path}: no frame number in the file name")
    return int(numbers[-1])


class ImageSequenceReader:
    """A video stored as one image file per frame, in the given order."""

    def __init__(self, name: str, paths: list[Path], fps: float = 30.0) -> None:
        if not paths:
            raise DataError(f"{name}: no image files")
        self.name = name
        self.paths = list(paths)
        self._fps = fps
        self._size: tuple[int, int] | None = None

    @classmethod
    def from_folder(cls, folder: str | Path, fps: float = 30.0) -> ImageSequenceReader:
        """All images in `folder`, sorted by the frame number in their names."""
        folder = Path(folder)
        if not folder.is_dir():
            raise DataError(f"{folder}: frame folder not found")
        paths = [p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
        if not paths:
            raise DataError(f"{folder}: no image files ({', '.join(IMAGE_SUFFIXES)}) in the frame folder")
        return cls(folder.name, sorted(paths, key=lambda p: (frame_number(p), p.name)), fps)

    @property
    def num_frames(self) -> int:
        return len(self.paths)

    @property
    def frame_size(self) -> tuple[int, int]:
        if self._size is None:
            self._size = self.frame(0).shape[:2]
        return self._size

    @property
    def stored_size(self) -> tuple[int, int]:
        """Images are read at their own size."""
        return self.frame_size

    @property
    def fps(self) -> float:
        return self._fps

    def missing(self) -> list[Path]:
        """Frame files that do not exist or are empty."""
        return [p for p in self.paths if not p.is_file() or p.stat().st_size == 0]

    def frame(self, index: int) -> np.ndarray:
        """Frame `index` as Array[H, W, 3] uint8 BGR."""
        _check_index(self.name, index, len(self.paths))
        path = self.paths[index]
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise DataError(f"{path}: cannot read image (frame {index} of {self.name}; missing or corrupt)")
        if self._size is not None and image.shape[:2] != self._size:
            raise DataError(f"{path}: frame {index} is {image.shape[:2]}, earlier frames {self._size}")
        return image

    def release(self) -> None:
        """Nothing to free: each frame is read from its file."""
