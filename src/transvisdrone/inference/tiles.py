"""Scale-aware tiling: a frame larger than the network input, seen at a given pixel scale, as overlapping
tiles of the input's size, and the tiles' detections merged back into the frame (DESIGN.md, "Scale").

At scale `s` (source pixels per input pixel) a H x W frame becomes a H/s x W/s image; where that is
larger than the `tile` x `tile` input it is covered by tiles of that size overlapping by `overlap`
pixels, evenly spread from edge to edge. Each tile owns a core region, the cores partitioning the
image (each border between two tiles at the middle of their overlap), and keeps only the detections
whose centre lies in its core: an object at most `overlap` pixels across is wholly inside the tile
that owns it, so one cut by a seam is found once, by that tile. Larger objects are left to the coarse
pass, the whole frame at the input size as without tiling, whose detections join the tiles' in one
class-aware NMS. Where both found one object, the coarse pass's box stands if it is at least half as
sure (it saw the object at no more than the size the detector learnt; a tile sees a larger drone
beyond it and boxes it badly, as on a zoomed camera), the tiles' otherwise (`merge_tiles`).

The geometry and merge are written here, not taken from sahi or supervision: the streaming engine
keeps one feature cache per tile (`stream.tiled`), which needs the tiles fixed per video and
identical in size, and core ownership instead of sahi's overlap-based merging makes "found once"
exact; the merge's NMS is torchvision's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch
from torchvision.ops import batched_nms, box_iou

from ..errors import ConfigError
from .postprocess import Detections

#: Share of the tile size that neighbouring tiles overlap by, by default (as sahi's 0.2).
OVERLAP_RATIO = 0.2


def _starts(length: int, tile: int, overlap: int) -> list[int]:
    """Tile starts along one axis: one tile if it fits, else evenly spread tiles from 0 to length - tile."""
    if length <= tile:
        return [0]
    count = math.ceil((length - overlap) / (tile - overlap))
    return [round(i * (length - tile) / (count - 1)) for i in range(count)]


def _cores(starts: list[int], tile: int, length: int) -> list[tuple[float, float]]:
    """The part of the axis each tile owns: from the middle of its overlap with the previous tile to the
    middle of its overlap with the next (the first from 0, the last to `length`)."""
    ends = [min(s + tile, length) for s in starts]
    cuts = [0.0] + [(ends[i] + starts[i + 1]) / 2 for i in range(len(starts) - 1)] + [float(length)]
    return list(zip(cuts[:-1], cuts[1:], strict=True))


@dataclass(frozen=True)
class TileGrid:
    """The tiles of one video's frames.

    Attributes:
        frame_size: (H, W) of the source frames, pixels.
        scale: Source pixels per tile pixel.
        image_size: (h, w) of the frame at that scale, the image the tiles cut.
        windows: Per tile (x0, y0, x1, y1) in the scaled image, all the same size.
        cores: Per tile (x0, y0, x1, y1), the part of the scaled image whose detections it keeps.
        grid: (columns, rows) of tiles.
        overlap: Pixels of the scaled image that neighbouring tiles share.
    """

    frame_size: tuple[int, int]
    scale: float
    image_size: tuple[int, int]
    windows: tuple[tuple[int, int, int, int], ...]
    cores: tuple[tuple[float, float, float, float], ...]
    grid: tuple[int, int]
    overlap: int

    @property
    def tiled(self) -> bool:
        """More than one tile: a frame that fits in one runs as without tiling."""
        return len(self.windows) > 1

    @property
    def tile_shape(self) -> tuple[int, int]:
        """(height, width) of the tiles (all of one size), pixels of the scaled image."""
        x0, y0, x1, y1 = self.windows[0]
        return y1 - y0, x1 - x0


def check_tile_scale(scale: float) -> None:
    """Refuse a scale that is not a positive, finite number (ConfigError)."""
    if isinstance(scale, bool) or not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
        raise ConfigError(f"a tile scale must be a positive number of source pixels per input pixel, got {scale}")


def plan_tiles(frame_size: tuple[int, int], scale: float, tile: int, overlap: int | None = None) -> TileGrid:
    """The tiles covering (H, W) frames at `scale` with `tile` x `tile` inputs overlapping by `overlap`
    pixels (default: `OVERLAP_RATIO` of the tile). Along an axis shorter than the tile, the tile is as
    long as the axis.

    Raises:
        ConfigError: A scale that is not positive, or an overlap not smaller than the tile.
    """
    check_tile_scale(scale)
    overlap = round(OVERLAP_RATIO * tile) if overlap is None else overlap
    if not 0 <= overlap < tile:
        raise ConfigError(f"a tile overlap of {overlap} px must be at least 0 and below the tile's {tile} px")
    h, w = frame_size
    image = (max(1, round(h / scale)), max(1, round(w / scale)))
    ys, xs = _starts(image[0], tile, overlap), _starts(image[1], tile, overlap)
    th, tw = min(tile, image[0]), min(tile, image[1])
    rows, cols = _cores(ys, th, image[0]), _cores(xs, tw, image[1])
    windows = tuple((x, y, x + tw, y + th) for y in ys for x in xs)
    cores = tuple((cx0, cy0, cx1, cy1) for cy0, cy1 in rows for cx0, cx1 in cols)
    return TileGrid((h, w), float(scale), image, windows, cores, (len(xs), len(ys)), overlap)


def tiling_summary(scale: float | str, grid: TileGrid | None = None) -> str:
    """How frames are tiled, for summary lines: `tiles 3x2 at scale 2 (+ the whole frame)`; without a
    grid (several videos, each its own) `tiles at scale 2 (+ the whole frame)`; `scale` a string
    (`"auto"`, before the first frame or over several videos) says so."""
    if isinstance(scale, str):
        return "tiling at each camera's trained scale (a larger frame: tiles + the whole frame)"
    at = f"scale {scale:g}"
    if grid is not None and not grid.tiled:
        return f"tiling at {at}: frames fit one tile"
    tiles = "tiles" if grid is None else f"tiles {grid.grid[0]}x{grid.grid[1]}"
    return f"{tiles} at {at} (+ the whole frame)"


def cut_tiles(frame: np.ndarray, grid: TileGrid) -> list[np.ndarray]:
    """The tiles of one frame (H, W[, 3]) uint8: the frame at the grid's scale, cut into its windows."""
    if frame.shape[:2] != grid.frame_size:
        raise ValueError(f"a {frame.shape[1]}x{frame.shape[0]} frame in a video of "
                         f"{grid.frame_size[1]}x{grid.frame_size[0]} frames")
    h, w = grid.image_size
    image = frame if (h, w) == frame.shape[:2] else cv2.resize(frame, (w, h), interpolation=cv2.INTER_AREA)
    return [np.ascontiguousarray(image[y0:y1, x0:x1]) for x0, y0, x1, y1 in grid.windows]


#: A whole-frame detection keeps its box over a tile's of the same object when scored at least this share of it.
COARSE_BOX_SHARE = 0.5
#: IoU from which a whole-frame and a tile detection whose centres lie in each other's box are one object.
SAME_OBJECT_IOU = 0.1


def merge_tiles(per_tile: Sequence[Detections], grid: TileGrid, coarse: Detections | None, iou: float,
                max_detections: int) -> Detections:
    """One frame's detections from its tiles' (tile pixels) and the coarse pass's (frame pixels).

    Each tile keeps the detections centred in its core, moved into the frame. Where the coarse pass and
    the tiles found the same object (`_same_object`), the coarse pass's box stands if it scored at least
    `COARSE_BOX_SHARE` of the tiles' best, with the higher score, and the tiles' go: it saw the object at
    no more than the size the detector learnt, where a tile at a larger scale sees a drone beyond that
    size and boxes it badly or in part (a zoomed camera). Otherwise the tiles' boxes stand (a small drone
    the whole frame shows at a few pixels). Then one class-aware NMS at `iou` over the tiles' and all the
    coarse pass's detections, and the `max_detections` best remain.
    """
    boxes, scores, classes = [], [], []
    for dets, (x0, y0, _, _), (cx0, cy0, cx1, cy1) in zip(per_tile, grid.windows, grid.cores, strict=True):
        placed = dets.boxes_xyxy.reshape(-1, 4) + np.array([x0, y0, x0, y0], np.float32)
        centre_x, centre_y = placed[:, [0, 2]].mean(1), placed[:, [1, 3]].mean(1)
        own = (centre_x >= cx0) & (centre_x < cx1) & (centre_y >= cy0) & (centre_y < cy1)
        boxes.append(placed[own] * grid.scale)
        scores.append(dets.scores[own])
        classes.append(dets.classes[own])
    all_boxes = np.concatenate(boxes).astype(np.float32)
    all_scores = np.concatenate(scores).astype(np.float32)
    all_classes = np.concatenate(classes).astype(np.int64)
    if coarse is not None:
        coarse_boxes = coarse.boxes_xyxy.reshape(-1, 4).astype(np.float32)
        coarse_scores = coarse.scores.astype(np.float32).copy()
        same = _same_object(coarse_boxes, coarse.classes, all_boxes, all_classes)  # [C, T]
        best = np.where(same, all_scores[None], -1.0).max(1, initial=-1.0)  # [C]: the tiles' best score
        wins = same.any(1) & (coarse_scores >= COARSE_BOX_SHARE * best)
        coarse_scores[wins] = np.maximum(coarse_scores[wins], best[wins])
        tiles_kept = ~same[wins].any(0)
        all_boxes = np.concatenate([all_boxes[tiles_kept], coarse_boxes])
        all_scores = np.concatenate([all_scores[tiles_kept], coarse_scores]).astype(np.float32)
        all_classes = np.concatenate([all_classes[tiles_kept], coarse.classes.astype(np.int64)])
    h, w = grid.frame_size
    all_boxes = np.clip(all_boxes, 0, [w, h, w, h]).astype(np.float32)
    keep = batched_nms(torch.from_numpy(all_boxes), torch.from_numpy(all_scores),
                       torch.from_numpy(all_classes.astype(np.int64)), iou)[:max_detections].numpy()
    return Detections(all_boxes[keep], all_scores[keep], all_classes[keep].astype(np.int64))


def _same_object(coarse: np.ndarray, coarse_classes: np.ndarray, tiles: np.ndarray, tile_classes: np.ndarray
                 ) -> np.ndarray:
    """Array[C, T] bool: the coarse pass's detection (Array[C, 4] xyxy) and the tiles' (Array[T, 4]) are one
    object: one class, the centre of either inside the other, and IoU at least `SAME_OBJECT_IOU` (so a loose
    box spanning many drones is none of them)."""
    if len(coarse) == 0 or len(tiles) == 0:
        return np.zeros((len(coarse), len(tiles)), bool)
    centres, coarse_centres = (tiles[:, :2] + tiles[:, 2:]) / 2, (coarse[:, :2] + coarse[:, 2:]) / 2

    def inside(points: np.ndarray, rects: np.ndarray) -> np.ndarray:  # [P, 2], [R, 4] -> [R, P]
        return ((points[None, :, 0] >= rects[:, None, 0]) & (points[None, :, 0] <= rects[:, None, 2])
                & (points[None, :, 1] >= rects[:, None, 1]) & (points[None, :, 1] <= rects[:, None, 3]))

    overlap = box_iou(torch.from_numpy(coarse), torch.from_numpy(tiles)).numpy() >= SAME_OBJECT_IOU
    return ((inside(centres, coarse) | inside(coarse_centres, tiles).T) & overlap
            & (coarse_classes[:, None] == tile_classes[None]))
