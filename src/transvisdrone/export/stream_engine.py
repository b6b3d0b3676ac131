"""An export's streaming engine, frames tiled at the weights' scale as PyTorch tiles them (`stream.tiled`).

The one tiling engine, `stream.tiled.TiledStreamingDetector`, runs here on an export's graphs: the coarse pass
(the whole frame) on its whole-frame parts, the tiles as the streams of one engine on its tile parts for that
tile shape (`export.onnx`, written for each shape a weights' scale cuts the export's frames into). So an export
tiles by default where `--backend torch` does, and gives its detections.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import TYPE_CHECKING

from ..errors import ConfigError
from ..inference.scale_choice import AUTO, TileScale
from ..inference.tiles import TileGrid
from ..stream.engine import StreamingDetector
from ..stream.tiled import TiledStreamingDetector
from ..weights.setup import InferenceSetup
from .onnx import tile_key
from .parts_backend import ExportedPartsBackend

if TYPE_CHECKING:
    from ..models.verifier import ClipVerifier

#: Opens an export's parts: the whole frame's (None), or those of `WxH` tiles.
OpenParts = Callable[[str | None], ExportedPartsBackend]


def export_stream_engine(open_parts: OpenParts, coarse: ExportedPartsBackend, tile_scale: TileScale,
                         conf: float = 0.25, iou: float = 0.45, max_detections: int = 300,
                         classes: Collection[int] | None = None, verifier: ClipVerifier | None = None
                         ) -> StreamingDetector | TiledStreamingDetector:
    """The engine `detect --backend onnxruntime|openvino` runs: frames whole, or tiled at `tile_scale`.

    Args:
        open_parts: Opens the export's tile parts (`open_parts("320x320")`) when a video is tiled.
        coarse: The export's whole-frame parts, opened (`open_parts(None)`).
        tile_scale: A scale, None (every frame whole) or `"auto"`: the scale the export's weights recorded for
            the video's kind of camera (whole frames where they record none, as manifests before tile parts).
        conf, iou, max_detections, classes, verifier: Of each engine, as `StreamingDetector`'s.

    Raises:
        ConfigError: At a video's first frame (as `StreamingDetector` refuses frames of another size): its
            tiles have a shape the export has no parts for; the message says which export to run.
    """
    def make(grid: TileGrid | None = None) -> StreamingDetector:
        backend = coarse if grid is None else open_parts(_tile_parts(coarse, grid, tile_scale))
        return StreamingDetector(backend, num_streams=1 if grid is None else len(grid.windows), conf=conf, iou=iou,
                                 max_detections=max_detections, classes=classes, verifier=verifier, square=False)

    if tile_scale is None or (tile_scale == AUTO and not coarse.scales):
        return make()
    setup = InferenceSetup(img_size=coarse.img_size, scales=coarse.scales)
    return TiledStreamingDetector(make, tile_scale, iou, max_detections, setup)


def _tile_parts(coarse: ExportedPartsBackend, grid: TileGrid, tile_scale: TileScale) -> str:
    """The `WxH` key of the export's parts for `grid`'s tiles, or ConfigError saying which export has them."""
    key = tile_key(grid.tile_shape)
    if key in coarse.tile_shapes:
        return key
    (h, w), scale = grid.frame_size, f"{grid.scale:g}"
    has = f"parts for {', '.join(coarse.tile_shapes)} tiles only" if coarse.tile_shapes else "no tile parts"
    asked = "" if tile_scale == AUTO else f" --tile-scale {scale}"
    raise ConfigError(f"at scale {scale}, {w}x{h} frames run as {grid.grid[0]}x{grid.grid[1]} tiles of {key}, and "
                      f"this export has {has}: export with --frame-size {w}x{h}{asked} (or run every frame whole "
                      f"with --tile-scale off)")
