"""Sources of frames for detection: a video file, a frame folder or glob, a camera or a stream URL.

Files are read in order, every frame. A live source (camera index, URL) is read by a background
thread that keeps only the latest frame, so a detector slower than the camera drops frames
rather than falling behind; the frame index counts every frame the camera delivered, so dropped
frames leave gaps. A live source ends when it reports no frame for `timeout_s` seconds.
"""

from __future__ import annotations

import glob
import sys
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..data.readers import IMAGE_SUFFIXES, VIDEO_SUFFIXES, ImageSequenceReader, frame_number, has_frame_number
from ..errors import DataError


@dataclass
class SourceFrame:
    """One frame: its index in the source (0-based), a name (AOT `img_name`) and the BGR image."""

    index: int
    name: str
    image: np.ndarray


class FrameSource(ABC):
    """Base of the sources: iterate once for `SourceFrame`s; `close` releases the device.

    Attributes:
        name: Short name for output files (file stem, folder name, `camera0`, URL host).
        fps: Frame rate (from the container or camera; 30 where unknown).
        num_frames: Frames to expect, None for live sources.
        live: True for cameras and stream URLs.
        dropped: Frames a live source delivered that were not processed.
        unreadable: Names of the frames skipped because they could not be read (`on_bad_frame="skip"`).
    """

    name: str = "frames"
    fps: float = 30.0
    num_frames: int | None = None
    live: bool = False
    dropped: int = 0
    unreadable: tuple[str, ...] = ()
    _cap: cv2.VideoCapture | None = None

    @abstractmethod
    def __iter__(self) -> Iterator[SourceFrame]:
        """The frames, in order; a source is iterated once."""

    def close(self) -> None:
        """Release the capture, where the source has one."""
        if self._cap is not None:
            self._cap.release()

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _grey_to_bgr(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image


class ArraySource(FrameSource):
    """Frames already in memory (BGR or grey uint8 arrays), e.g. for `Detector.stream`."""

    def __init__(self, frames: Iterable[np.ndarray], name: str = "frames", fps: float = 30.0) -> None:
        self.frames, self.name, self.fps = frames, name, fps
        self.num_frames = len(frames) if hasattr(frames, "__len__") else None

    def __iter__(self) -> Iterator[SourceFrame]:
        for i, frame in enumerate(self.frames):
            yield SourceFrame(i, f"{self.name}_{i:06d}", _grey_to_bgr(np.asarray(frame)))


class VideoFileSource(FrameSource):
    """A video file, decoded forward once."""

    def __init__(self, path: Path) -> None:
        self.path, self.name = path, path.stem
        self._cap = cv2.VideoCapture(str(path))
        if not self._cap.isOpened():
            raise DataError(f"{path}: cannot open video (corrupt, truncated or unsupported codec)")
        self.fps = float(self._cap.get(cv2.CAP_PROP_FPS)) or 30.0
        count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.num_frames = count if count > 0 else None  # the container's count: a progress estimate

    def __iter__(self) -> Iterator[SourceFrame]:
        index = 0
        while True:
            ok, frame = self._cap.read()
            if not ok:
                return
            yield SourceFrame(index, f"{self.name}_{index:06d}", _grey_to_bgr(frame))
            index += 1


class ImageFilesSource(FrameSource):
    """Image files in frame-number order (the data pipeline's `ImageSequenceReader`).

    Args:
        reader: The files, in order.
        on_bad_frame: `stop`: an unreadable file (corrupt, or of another size) raises `DataError`
            naming it; `skip`: it is left out with a warning on stderr and listed in `unreadable`
            (the frame indices of the files after it stay their positions, leaving a gap).
    """

    def __init__(self, reader: ImageSequenceReader, on_bad_frame: str = "stop") -> None:
        if on_bad_frame not in ("stop", "skip"):
            raise ValueError(f"on_bad_frame must be 'stop' or 'skip', got {on_bad_frame!r}")
        self.reader, self.name, self.fps = reader, reader.name, reader.fps
        self.num_frames = reader.num_frames
        self.on_bad_frame = on_bad_frame
        self.unreadable = ()

    def __iter__(self) -> Iterator[SourceFrame]:
        for i, path in enumerate(self.reader.paths):
            try:
                image = self.reader.frame(i)
            except DataError as err:
                if self.on_bad_frame == "stop":
                    raise DataError(f"{err} (detect --on-bad-frame skip skips such frames)") from None
                print(f"WARNING skipped {err}", file=sys.stderr)
                self.unreadable = (*self.unreadable, path.name)
                continue
            yield SourceFrame(i, path.name, image)


class LiveSource(FrameSource):
    """A camera (index) or stream URL read by a background thread that keeps the latest frame.

    Args:
        target: Camera index or URL, as `cv2.VideoCapture` takes it.
        name: Output name.
        timeout_s: End the stream after this long without a new frame (camera unplugged, stream over).
    """

    live = True

    def __init__(self, target: int | str, name: str, timeout_s: float = 5.0) -> None:
        self.target, self.name, self.timeout_s = target, name, timeout_s
        self._cap = cv2.VideoCapture(target)
        if not self._cap.isOpened():
            raise DataError(f"{target}: cannot open camera or stream")
        self.fps = float(self._cap.get(cv2.CAP_PROP_FPS)) or 30.0
        self._latest: tuple[int, np.ndarray] | None = None
        self._delivered = 0
        self._ended = False
        self._ready = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name=f"capture {name}", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        last_frame = time.monotonic()
        while not self._stop.is_set():
            ok, frame = self._cap.read()
            if not ok:
                # a network stream may stall and recover; give up only after `timeout_s`
                if time.monotonic() - last_frame > self.timeout_s:
                    break
                time.sleep(0.01)
                continue
            last_frame = time.monotonic()
            with self._ready:
                if self._latest is not None:
                    self.dropped += 1
                self._latest = (self._delivered, frame)
                self._delivered += 1
                self._ready.notify()
        with self._ready:
            self._ended = True
            self._ready.notify()

    def __iter__(self) -> Iterator[SourceFrame]:
        while True:
            with self._ready:
                self._ready.wait_for(lambda: self._latest is not None or self._ended)
                if self._latest is None:
                    return
                index, frame = self._latest
                self._latest = None
            yield SourceFrame(index, f"{self.name}_{index:06d}", _grey_to_bgr(frame))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=self.timeout_s + 1.0)
        super().close()


def _images(paths: list[Path], name: str, on_bad_frame: str) -> ImageFilesSource:
    """The images among `paths`, in frame-number order; files that are not images, and (where some
    names hold a frame number) images without one, are left out with one warning naming them."""
    images = [p for p in paths if p.suffix.lower() in IMAGE_SUFFIXES]
    if not images:
        raise DataError(f"{name}: no image files ({', '.join(IMAGE_SUFFIXES)})")
    skipped = [f"{p.name} (not an image: {', '.join(IMAGE_SUFFIXES)})" for p in paths
               if p.suffix.lower() not in IMAGE_SUFFIXES]
    numbered = [p for p in images if has_frame_number(p)]
    if numbered:
        skipped += [f"{p.name} (no frame number in its name)" for p in images if not has_frame_number(p)]
        images = sorted(numbered, key=lambda p: (frame_number(p), p.name))
    else:  # no name holds a number (a single photo, say): their name order
        images = sorted(images, key=lambda p: p.name)
    if skipped:
        shown = ", ".join(sorted(skipped)[:5]) + (f" and {len(skipped) - 5} more" if len(skipped) > 5 else "")
        print(f"WARNING {name}: skipped {len(skipped)} of {len(paths)} files: {shown}", file=sys.stderr)
    return ImageFilesSource(ImageSequenceReader(name, images), on_bad_frame)


def open_source(source: str | int | Path | Iterable[np.ndarray], live_timeout_s: float = 5.0,
                on_bad_frame: str = "stop") -> FrameSource:
    """Open what `detect SOURCE` names.

    Args:
        source: A camera index (int or digits), a URL (`rtsp://`, `http://`, ...), a video file,
            a folder of frames, a glob of frames (`'clip/*.png'`), or an iterable of BGR arrays.
        live_timeout_s: How long a live source may deliver nothing before it counts as ended.
        on_bad_frame: For image files: `stop` at an unreadable one, or `skip` it (`ImageFilesSource`).

    Raises:
        DataError: Nothing at that path, an unreadable video, no images, a camera that does not open.
    """
    if isinstance(source, FrameSource):
        return source
    if not isinstance(source, str | int | Path):
        return ArraySource(source)
    text = str(source)
    if isinstance(source, int) or text.isdigit():
        return LiveSource(int(text), f"camera{text}", live_timeout_s)
    if "://" in text:
        return LiveSource(text, text.split("://", 1)[1].split("/")[0].replace(":", "_") or "stream", live_timeout_s)
    path = Path(text)
    if path.is_dir():
        return _images(sorted(path.iterdir()), path.name, on_bad_frame)
    if path.is_file():
        if path.suffix.lower() in VIDEO_SUFFIXES:
            return VideoFileSource(path)
        if path.suffix.lower() in IMAGE_SUFFIXES:
            return _images([path], path.stem, on_bad_frame)
        raise DataError(f"{path}: not a video ({', '.join(VIDEO_SUFFIXES)}) or image file")
    if any(ch in text for ch in "*?["):
        matches = [Path(p) for p in glob.glob(text, recursive=True)]
        if not matches:
            raise DataError(f"{text}: the pattern matches no file")
        return _images(matches, path.parent.name or "frames", on_bad_frame)
    raise DataError(f"{text}: no such file or folder (nor a camera index or URL)")
