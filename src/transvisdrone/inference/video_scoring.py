"""Scoring frames of one video on their causal clips, whole or in tiles: the loop behind
`Detector.predict` and evaluation's `detect_video`.

Frames are read in increasing order, each once. Each frame's backbone + neck features are computed
once (its tiles in one batch, `inference.tiles`), kept only while a pending clip still needs them,
and reused by every clip they appear in; the temporal blocks, head and NMS run for the scored frames
only. With a tile grid every tile is a video of its own (the tile's clip is the same tile over the
clip's frames, as in tiled streaming, `stream.tiled`), the whole frame runs as without tiling (the
coarse pass), and the two are merged (`inference.tiles.merge_tiles`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..data.clips import clip_indices
from ..data.letterbox import Letterbox, letterbox_params
from .clip_runner import ClipRunner
from .postprocess import Detections
from .tiles import TileGrid, cut_tiles, merge_tiles
from .verify import at_source_size


@dataclass
class _Frame:
    """One read frame: its features (per level Tensor[V, C, H, W]; with tiles per level Tensor[V, K, C, h, w])
    and, for the verifier, its pixels at the source size and its tiles (None without a verifier)."""

    whole: list[torch.Tensor]
    tiles: list[torch.Tensor] | None
    image: np.ndarray | None
    tile_images: list[np.ndarray] | None


def score_video(runner: ClipRunner, read: Callable[[int], np.ndarray], frame_size: tuple[int, int],
                frames: Sequence[int], num_frames: int, grid: TileGrid | None = None,
                on_scored: Callable[[int], None] | None = None) -> tuple[list[Detections], int]:
    """Detections of `frames` of one video, each on its causal clip `clip_indices(f, num_frames)`.

    Args:
        runner: The model, verifier and settings (`runner.settings.img_size` is the input of the whole
            frame and the side of a tile).
        read: Frame index -> frame (H', W'[, 3]) uint8; a frame smaller than `frame_size` (a shrunk cache)
            is resized by the letterbox, and to the source size for tiles and the verifier.
        frame_size: (H, W) of the source frames; boxes come out in its pixels.
        frames: Scored frames, increasing.
        grid: Tiles of the frames (`tiles.plan_tiles` for `frame_size`), or None (or one tile): frames whole.
        on_scored: Called with the number of frames just scored (progress).

    Returns:
        (one `Detections` per scored frame, frames run through backbone + neck).
    """
    grid = grid if grid is not None and grid.tiled else None
    settings, verify = runner.settings, runner.verifier is not None
    stride = max(runner.model.cfg.strides)
    box = letterbox_params(frame_size, settings.img_size, stride, square=False)
    tile_box = None if grid is None else letterbox_params(grid.tile_shape, settings.img_size, stride, square=False)
    batch = settings.batch_size if grid is None else max(1, settings.batch_size // len(grid.windows))
    clips = [clip_indices(f, num_frames, 1) for f in frames]
    needed = sorted({i for clip in clips for i in clip})
    store: dict[int, _Frame] = {}
    results: list[Detections] = []
    ready = 0  # clips[:ready] have every frame's features
    for start in range(0, len(needed), batch):
        chunk = needed[start:start + batch]
        store.update(_extract(runner, {i: read(i) for i in chunk}, frame_size, box, grid, tile_box, verify))
        while ready < len(clips) and clips[ready][-1] <= chunk[-1]:
            ready += 1
        final = start + batch >= len(needed)
        while ready - len(results) >= batch or (final and ready > len(results)):
            pending = clips[len(results):min(ready, len(results) + batch)]
            results += _detect(runner, [[store[i] for i in clip] for clip in pending], box, grid, tile_box)
            if on_scored is not None:
                on_scored(len(pending))
        if len(results) < len(clips):  # drop frames no pending clip needs
            for i in [i for i in store if i < clips[len(results)][0]]:
                del store[i]
    return results, len(needed)


def _extract(runner: ClipRunner, read: dict[int, np.ndarray], frame_size: tuple[int, int], box: Letterbox,
             grid: TileGrid | None, tile_box: Letterbox | None, verify: bool) -> dict[int, _Frame]:
    """Backbone + neck of a chunk of frames (index -> frame): the whole frames in one batch, their tiles in another."""
    indices = list(read)
    whole = runner.extract([read[i] for i in indices], box)  # per level [V, N, C, H, W]
    images = {i: at_source_size(frame, frame_size) for i, frame in read.items()} if verify or grid is not None else {}
    cut = {i: cut_tiles(images[i], grid) for i in indices} if grid is not None else {}
    tiles = None
    if grid is not None:
        k = len(grid.windows)
        flat = runner.extract([tile for i in indices for tile in cut[i]], tile_box)  # per level [V, N*K, C, h, w]
        tiles = [x.view(x.shape[0], len(indices), k, *x.shape[2:]) for x in flat]  # per level [V, N, K, C, h, w]
    return {i: _Frame([x[:, n] for x in whole], None if tiles is None else [x[:, n] for x in tiles],
                      images.get(i) if verify else None, cut.get(i) if verify else None)
            for n, i in enumerate(indices)}


def _detect(runner: ClipRunner, clips: list[list[_Frame]], box: Letterbox, grid: TileGrid | None,
            tile_box: Letterbox | None) -> list[Detections]:
    """Detections of the newest frame of each clip (its frames oldest first): the whole frame's and, with
    tiles, every tile's on the same tile over the clip, merged."""
    verify = runner.verifier is not None
    levels = [torch.stack([torch.stack([f.whole[level] for f in clip], dim=1) for clip in clips], dim=1)
              for level in range(len(clips[0][0].whole))]  # per level [V, B, T, C, H, W]
    images = [[f.image for f in clip] for clip in clips] if verify else None
    whole = runner.detect(levels, [box] * len(clips), images)
    if grid is None:
        return whole
    k = len(grid.windows)
    levels = [torch.stack([torch.stack([f.tiles[level] for f in clip], dim=2) for clip in clips], dim=1).flatten(1, 2)
              for level in range(len(clips[0][0].tiles))]  # per level [V, B*K, T, C, h, w], clip-major
    images = [[f.tile_images[t] for f in clip] for clip in clips for t in range(k)] if verify else None
    per_tile = runner.detect(levels, [tile_box] * (len(clips) * k), images)
    settings = runner.settings
    return [merge_tiles(per_tile[b * k:(b + 1) * k], grid, whole[b], settings.iou, settings.max_detections)
            for b in range(len(clips))]
