"""What `transvisdrone data check` and `data show` report: split statistics and drawn frames."""

from __future__ import annotations

import cv2
import numpy as np

from .dataset import ClipSample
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
        rows = sample.targets[sample.targets[:, 0] == t, 2:].numpy()
        xyxy = np.concatenate([rows[:, :2] - rows[:, 2:] / 2, rows[:, :2] + rows[:, 2:] / 2], axis=1) * size
        tile = draw_boxes(np.ascontiguousarray(frame), xyxy, (0, 255, 0))
        cv2.putText(
            tile, f"{sample.frames[t].item()}", (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1
        )
        tiles.append(cv2.copyMakeBorder(tile, 0, 0, 0, 4, cv2.BORDER_CONSTANT, value=(255, 255, 255)))
    return np.concatenate(tiles, axis=1)
