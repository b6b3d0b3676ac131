"""Decoded-frame cache: a video file decoded once into a raw uint8 array on disk, memory-mapped.

Seeking in a compressed video is slow and, with OpenCV, not always frame-exact, so random access for
training goes through this cache. Each source gets its own folder (named by its absolute path),
holding `frames.u8` (Array[N, H, W, C] uint8, C = 1 for grey video, 3 for BGR) and `meta.json`. The
entry is rebuilt when the source's size or modification time changes. Disk cost is N*H*W*C bytes
(a 10 s grey 320x256 clip: 25 MB; 10 s of colour 1920x1080: 1.9 GB). With `max_side`, frames are
stored shrunk (INTER_AREA) so that their longer side is at most `max_side`: a cache at training
resolution (10 s of 1920x1080 at max_side 640: 210 MB). Labels stay in source pixels.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import DataError

#: Bumped when the on-disk layout changes, so old entries are rebuilt.
CACHE_VERSION = 2


@dataclass(frozen=True)
class CacheMeta:
    """What `meta.json` records about a cached video: `height`/`width` of the source's frames,
    `stored_height`/`stored_width` of the frames in `frames.u8` (smaller with `max_side`)."""

    source: str
    source_size: int
    source_mtime_ns: int
    num_frames: int
    height: int
    width: int
    channels: int
    fps: float
    stored_height: int
    stored_width: int
    version: int = CACHE_VERSION


class _NotGrey(Exception):
    """A frame of a video decoded so far as grey had colour; decode again in colour."""


def cache_folder(cache_dir: Path, source: Path, max_side: int | None = None) -> Path:
    """The cache folder of `source`: `<cache_dir>/<stem>-<hash of the absolute path>[-<max_side>]`."""
    digest = hashlib.sha1(str(source.resolve()).encode()).hexdigest()[:12]
    return cache_dir / (f"{source.stem}-{digest}" + (f"-{max_side}" if max_side else ""))


def stored_size(height: int, width: int, max_side: int | None) -> tuple[int, int]:
    """(height, width) of a frame shrunk so that its longer side is at most `max_side` (never enlarged)."""
    if not max_side or max(height, width) <= max_side:
        return height, width
    r = max_side / max(height, width)
    return max(1, round(height * r)), max(1, round(width * r))


def open_capture(path: Path) -> cv2.VideoCapture:
    """An opened `cv2.VideoCapture`, or a DataError naming the file."""
    if not path.is_file():
        raise DataError(f"{path}: video file not found")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise DataError(f"{path}: cannot open video (corrupt, truncated or unsupported codec)")
    return cap


def is_grey(frame: np.ndarray) -> bool:
    """True if an Array[H, W, 3] BGR frame has three equal channels."""
    return bool(np.array_equal(frame[..., 0], frame[..., 1]) and np.array_equal(frame[..., 0], frame[..., 2]))


def _decode(source: Path, out: Path, grey: bool, max_side: int | None) -> tuple[int, int, int, float]:
    """Decode every frame of `source` into raw file `out` (shrunk to `max_side`); returns the
    (frames, height, width, fps) of the source."""
    cap = open_capture(source)
    declared = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    fps = float(cap.get(cv2.CAP_PROP_FPS)) or 30.0
    count, shape, stored = 0, None, None
    try:
        with open(out, "wb") as fh:
            while True:
                ok, frame = cap.read()
                if not ok:
                    break
                if shape is None:
                    shape, stored = frame.shape, stored_size(*frame.shape[:2], max_side)
                elif frame.shape != shape:
                    raise DataError(
                        f"{source}: frame {count} is {frame.shape[:2]}, earlier frames {shape[:2]}"
                    )
                if grey and not is_grey(frame):
                    raise _NotGrey
                if stored != shape[:2]:
                    frame = cv2.resize(frame, stored[::-1], interpolation=cv2.INTER_AREA)
                fh.write(np.ascontiguousarray(frame[..., 0] if grey else frame).tobytes())
                count += 1
    finally:
        cap.release()
    if count == 0 or shape is None:
        raise DataError(f"{source}: no frame could be decoded (corrupt or truncated video)")
    # Containers may round their frame count; a large shortfall means the stream ends early.
    if declared > 0 and count < declared - max(2, declared // 100):
        raise DataError(
            f"{source}: decoded only {count} of the {declared} frames the container declares "
            f"(truncated video?)"
        )
    return count, shape[0], shape[1], fps


def _first_frame_grey(source: Path) -> bool:
    cap = open_capture(source)
    ok, frame = cap.read()
    cap.release()
    if not ok:
        raise DataError(f"{source}: no frame could be decoded (corrupt or truncated video)")
    return is_grey(frame)


def build_cache(source: Path, folder: Path, max_side: int | None = None) -> CacheMeta:
    """Decode `source` into `folder` (atomically: a reader never sees a half-written entry)."""
    folder.mkdir(parents=True, exist_ok=True)
    stat = source.stat()
    tmp = folder / f"frames.u8.tmp{os.getpid()}"
    grey = _first_frame_grey(source)
    try:
        try:
            n, h, w, fps = _decode(source, tmp, grey, max_side)
        except _NotGrey:
            grey = False
            n, h, w, fps = _decode(source, tmp, grey, max_side)
        os.replace(tmp, folder / "frames.u8")
    except OSError as err:
        raise DataError(
            f"{source}: cannot write its decoded-frame cache in {folder.parent}: {err.strerror or err} "
            f"(free disk space, pick another --cache-dir, or shrink the cache with cache_max_side)"
        ) from None
    finally:
        tmp.unlink(missing_ok=True)
    meta = CacheMeta(str(source.resolve()), stat.st_size, stat.st_mtime_ns, n, h, w, 1 if grey else 3, fps,
                     *stored_size(h, w, max_side))
    meta_tmp = folder / f"meta.json.tmp{os.getpid()}"
    meta_tmp.write_text(json.dumps(meta.__dict__))
    os.replace(meta_tmp, folder / "meta.json")
    return meta


def load_meta(source: Path, folder: Path) -> CacheMeta | None:
    """The entry's metadata if it exists and still matches `source`, else None."""
    try:
        meta = CacheMeta(**json.loads((folder / "meta.json").read_text()))
    except (OSError, ValueError, TypeError):
        return None
    stat = source.stat()
    fresh = (
        meta.version == CACHE_VERSION
        and meta.source_size == stat.st_size
        and meta.source_mtime_ns == stat.st_mtime_ns
        and (folder / "frames.u8").is_file()
    )
    return meta if fresh else None


def ensure_cache(source: Path, cache_dir: Path, max_side: int | None = None) -> tuple[CacheMeta, Path]:
    """The fresh cache entry of `source` (building it if missing or stale) and its frames file."""
    if not source.is_file():
        raise DataError(f"{source}: video file not found")
    folder = cache_folder(cache_dir, source, max_side)
    meta = load_meta(source, folder) or build_cache(source, folder, max_side)
    return meta, folder / "frames.u8"


def open_frames(meta: CacheMeta, frames_file: Path) -> np.memmap:
    """Memory-map the cached frames as Array[N, H, W, C] uint8 (read-only)."""
    shape = (meta.num_frames, meta.stored_height, meta.stored_width, meta.channels)
    return np.memmap(frames_file, dtype=np.uint8, mode="r", shape=shape)
