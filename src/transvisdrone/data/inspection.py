"""What `transvisdrone data check|show|bench` report: split statistics, drawn frames, loader speed."""

from __future__ import annotations

import time
from collections.abc import Iterable

import cv2
import numpy as np

from ..ops import cxcywh_to_xyxy
from .dataset import ClipSample
from .readers import ImageSequenceReader
from .video import Video

#: Box-size bins by the longer box side in original-frame pixels.
SIZE_BINS = ("<16", "16-32", "32-64", ">64")
_EDGES = np.array([16, 32, 64])


def split_stats(videos: list[Video]) -> dict[str, object]:
    """Counts over the frames of interest of `videos`.

    Returns:
        `videos`; `frames`; `labelled_frames` (frames holding at least one box, what Dogfight calls
        annotated frames); `negative_frames` (known to hold no target); `unlabelled_frames`;
        `boxes`; `clipped_boxes` (reached past the border, clipped); `box_sizes` (count per
        `SIZE_BINS` bin of the longer box side, px).
    """
    stats = {
        "videos": len(videos),
        "frames": 0,
        "labelled_frames": 0,
        "negative_frames": 0,
        "unlabelled_frames": 0,
        "boxes": 0,
        "clipped_boxes": 0,
    }
    sizes = np.zeros(len(SIZE_BINS), np.int64)
    for video in videos:
        span = video.frames_of_interest()
        labels = video.labels
        entries = {f: b for f, b in labels.boxes.items() if f in span}
        positive = sum(1 for b in entries.values() if len(b))
        rest = len(span) - len(entries)
        stats["frames"] += len(span)
        stats["labelled_frames"] += positive
        stats["negative_frames"] += len(entries) - positive + (rest if labels.rest_labelled else 0)
        stats["unlabelled_frames"] += 0 if labels.rest_labelled else rest
        stats["clipped_boxes"] += labels.num_clipped
        boxes = np.concatenate([np.zeros((0, 4), np.float32), *entries.values()])
        stats["boxes"] += len(boxes)
        longer = np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])
        sizes += np.bincount(np.searchsorted(_EDGES, longer, side="right"), minlength=len(SIZE_BINS))
    stats["box_sizes"] = dict(zip(SIZE_BINS, (int(n) for n in sizes), strict=True))
    return stats


def missing_frames(videos: list[Video]) -> list[str]:
    """One message per image-sequence video with missing or empty frame files (video files are
    checked whole when their frames are decoded)."""
    problems = []
    for video in videos:
        missing = video.reader.missing() if isinstance(video.reader, ImageSequenceReader) else []
        if missing:
            shown = ", ".join(str(p) for p in missing[:3])
            problems.append(f"{video.name}: {len(missing)} frame file(s) missing or empty: {shown}")
    return problems


def draw_boxes(
    image: np.ndarray, boxes_xyxy: np.ndarray, colour: tuple[int, int, int] = (0, 0, 255)
) -> np.ndarray:
    """A copy of Array[H, W, 3] uint8 `image` with Array[n, 4] pixel boxes outlined 1 px outside them."""
    out = image.copy()
    for x1, y1, x2, y2 in np.asarray(boxes_xyxy).reshape(-1, 4):
        cv2.rectangle(out, (int(x1) - 1, int(y1) - 1), (int(np.ceil(x2)), int(np.ceil(y2))), colour, 1)
    return out


def render_frame(video: Video, frame: int) -> np.ndarray:
    """Frame `frame` of `video` (BGR) with its boxes drawn."""
    return draw_boxes(video.frame(frame), video.boxes(frame)[0])


def render_clip(sample: ClipSample) -> np.ndarray:
    """The T frames of a clip sample side by side (BGR), each with its boxes and frame index."""
    clip = sample.clip.permute(0, 2, 3, 1).numpy()[..., ::-1]  # T,RGB,H,W -> T,H,W,BGR
    size = np.array(clip.shape[1:3][::-1] * 2, np.float32)  # w, h, w, h
    tiles = []
    for t, frame in enumerate(clip):
        xyxy = cxcywh_to_xyxy(sample.targets[sample.targets[:, 0] == t, 2:]).numpy() * size
        tile = draw_boxes(np.ascontiguousarray(frame), xyxy, (0, 255, 0))
        cv2.putText(
            tile, f"{sample.frames[t].item()}", (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1
        )
        tiles.append(cv2.copyMakeBorder(tile, 0, 0, 0, 4, cv2.BORDER_CONSTANT, value=(255, 255, 255)))
    return np.concatenate(tiles, axis=1)


def loader_throughput(loader: Iterable[dict], batches: int, warmup: int = 2) -> dict[str, float]:
    """Clips per second a loader delivers, timed over `batches` batches after `warmup` (which
    absorb worker start-up).

    Returns:
        `clips_per_s`, `clips`, `seconds`, `batches` (fewer if the loader ran out).
    """
    clips, timed, start = 0, 0, time.perf_counter()
    for i, batch in enumerate(loader):
        if i == warmup:
            clips, start = 0, time.perf_counter()
        clips += batch["clips"].shape[0]
        timed = i - warmup + 1
        if timed >= batches:
            break
    seconds = time.perf_counter() - start
    return {
        "clips_per_s": clips / seconds if timed > 0 else 0.0,
        "clips": clips,
        "seconds": seconds,
        "batches": max(timed, 0),
    }
