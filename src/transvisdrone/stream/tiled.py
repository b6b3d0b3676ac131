"""Tiled streaming: every tile of a frame a stream of its own, so each keeps its causal clip of features.

The tiles (`inference.tiles`) are fixed by the first frame: its size, and with the scale `"auto"` its kind
of camera (`inference.scale_choice`). They run as the streams of one
`StreamingDetector`, batched in one backbone + neck call per frame, each with its own feature
cache (the temporal blocks see the same tile over T frames, and each tile of each frame is
extracted once); the whole frame runs as a second, single-stream engine (the coarse pass), and
the two are merged as `Detector.predict(..., tile_scale=)` merges them, so streaming equals clip
scoring, tile for tile. The engines come from a factory, so the same tiling runs on PyTorch and on an
export's graphs (`export.stream_engine`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..inference.postprocess import Detections
from ..inference.scale_choice import TileScale, choose_tile_scale
from ..inference.tiles import TileGrid, cut_tiles, merge_tiles, plan_tiles, tiling_summary
from ..weights.setup import InferenceSetup
from .engine import StreamingDetector

#: Builds an engine at each frame's letterbox (`square=False`): with None the coarse pass (one stream, the whole
#: frame), with a grid the tiles' (one stream per tile of `grid.windows`, all of one size).
EngineFactory = Callable[[TileGrid | None], StreamingDetector]


class TiledStreamingDetector:
    """A single-stream engine that sees each frame at `scale` as overlapping input-sized tiles.

    Args:
        make_engine: Builds the engines: `make_engine(None)` for the coarse pass, `make_engine(grid)` for the
            tiles of a video's `grid` (at its first frame, once the coarse pass has taken that frame).
        scale: Source pixels per input pixel, or `"auto"`: `setup`'s for the video's kind of camera.
        iou, max_detections: Of the merge (as the engines').
        setup: The weights' inference setup (for `"auto"`).
    """

    def __init__(self, make_engine: EngineFactory, scale: TileScale, iou: float, max_detections: int,
                 setup: InferenceSetup | None = None) -> None:
        self.make_engine, self.scale, self.iou, self.max_detections = make_engine, scale, iou, max_detections
        self.setup = setup or InferenceSetup()
        self.coarse = make_engine(None)
        self.img_size = self.coarse.img_size
        self.video_scale: float | None = None
        self.grid: TileGrid | None = None
        self.tiles: StreamingDetector | None = None
        self.started = False

    def __call__(self, frame: np.ndarray) -> Detections:
        """The next frame (BGR (H, W, 3) or grey (H, W) uint8) -> its `Detections`, original pixels."""
        first = not self.started
        if first:
            self.started = True
            self.video_scale = choose_tile_scale(self.scale, self.setup, frame)
            if self.video_scale is not None:
                self.grid = plan_tiles(frame.shape[:2], self.video_scale, self.img_size)
        coarse = self.coarse(frame)  # first: an engine that refuses the frame does so before any tiles are built
        if first and self.grid is not None and self.grid.tiled:
            self.tiles = self.make_engine(self.grid)
        if self.tiles is None:
            return coarse
        per_tile = self.tiles.update(cut_tiles(frame, self.grid))
        return merge_tiles(per_tile, self.grid, coarse, self.iou, self.max_detections)

    def reset(self) -> None:
        """Forget the video: the next frame starts new clips (and may have another size)."""
        self.coarse.reset()
        self.video_scale, self.grid, self.tiles, self.started = None, None, None, False

    def input_size(self, stream: int = 0) -> tuple[int, int] | None:
        """(height, width) of the coarse pass's network input, None before the first frame."""
        return self.coarse.input_size(stream)

    @property
    def tiling(self) -> str | None:
        """How frames are tiled, for summary lines (`inference.tiles.tiling_summary`); None when frames run whole."""
        if self.started and self.video_scale is None:
            return None
        return tiling_summary(self.scale if self.video_scale is None else self.video_scale, self.grid)
