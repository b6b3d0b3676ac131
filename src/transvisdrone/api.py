"""The Python API: `Detector` wraps a model with preprocessing, clip assembly and postprocessing."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from .config import ModelConfig
from .errors import ConfigError
from .inference.clip_runner import ClipRunner, InferenceSettings
from .inference.postprocess import Detections
from .inference.scale_choice import AUTO, TileScale, choose_tile_scale, tile_option
from .inference.tiles import TileGrid, plan_tiles
from .inference.video_scoring import score_video
from .models import TransVisDrone, build_model
from .models.verifier import ClipVerifier
from .weights.format import inference_setup, model_from_weights, save_weights, shipped_weights
from .weights.setup import InferenceSetup
from .weights.verifier_file import chosen_verifier, load_verifier

if TYPE_CHECKING:
    from .stream.engine import FrameResult, StreamingDetector
    from .stream.tiled import TiledStreamingDetector
    from .stream.tracker import ByteTracker


class Detector:
    """A ready-to-use drone detector.

    Example:
        >>> det = Detector.from_config(ModelConfig.preset("n", num_frames=3))
        >>> results = det.predict(list_of_bgr_frames)   # one `Detections` per frame

    Attributes:
        verifier: A `models.verifier.ClipVerifier` that rescores every detection from crops of the frames
            themselves, or None (the detector alone); it sees the last of the model's clip frames.
        setup: How the weights are meant to be run (`weights.setup.InferenceSetup`): `predict` and
            `stream` default to its input size.
    """

    def __init__(self, model: TransVisDrone, device: str | torch.device = "cpu",
                 verifier: ClipVerifier | None = None, setup: InferenceSetup | None = None) -> None:
        self.setup = setup or InferenceSetup()
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.cfg: ModelConfig = model.cfg
        if verifier is not None and verifier.cfg.num_frames > self.cfg.num_frames:
            raise ConfigError(f"the verifier looks at clips of {verifier.cfg.num_frames} frames, more than the "
                              f"detector's {self.cfg.num_frames}")
        self.verifier = verifier.to(self.device).eval() if verifier is not None else None

    @classmethod
    def from_config(cls, cfg: ModelConfig, device: str | torch.device = "cpu") -> Detector:
        """A detector with freshly initialised weights (for training or testing)."""
        return cls(build_model(cfg), device)

    @classmethod
    def from_weights(cls, path: str | Path | None = None, device: str | torch.device = "cpu",
                     verifier: str | Path | bool | None = True) -> Detector:
        """Load a safetensors weights file written by this package: its model config and its
        `InferenceSetup` (input size, native-resolution flag, the verifier that belongs with it)
        travel inside. With no path, the weights shipped with the package (as `shipped`).

        Args:
            verifier: True: the verifier the weights name, from their folder (none if they name
                none); False or None: the detector alone; a path: that verifier file.
        """
        path = Path(path) if path is not None else shipped_weights()
        setup = inference_setup(path)
        chosen = chosen_verifier(path, setup, verifier)
        checker = load_verifier(chosen) if chosen else None  # the smaller file first: a bad one fails at once
        return cls(model_from_weights(path), device, checker, setup)

    @classmethod
    def shipped(cls, device: str | torch.device = "cpu") -> Detector:
        """The detector shipped with the package (trained on real drone video) with its verifier."""
        return cls.from_weights(shipped_weights(), device)

    def save(self, path: str | Path) -> None:
        """Write the weights, config and inference setup (without a verifier) to a safetensors file."""
        save_weights(self.model, path, metadata=replace(self.setup, verifier=None).to_metadata())

    @torch.inference_mode()
    def predict(self, frames: Sequence[np.ndarray] | np.ndarray, img_size: int | None = None, conf: float = 0.25,
                iou: float = 0.45, max_detections: int = 300, batch_size: int = 8,
                classes: Sequence[int | str] | None = None, augment: bool = False,
                tile_scale: TileScale = AUTO) -> list[Detections]:
        """Detect in consecutive frames of one video; frame f is scored on the causal clip ending at f.

        Each frame's backbone + neck features are computed once (its tiles in one batch) and reused by
        every clip it is in (`inference.video_scoring`).

        Args:
            frames: Consecutive frames, each (H, W, 3) BGR uint8 as OpenCV reads them, or (H, W) grey.
            img_size: Longer side of the network input, in pixels, every frame whole at it; None: as the
                weights were trained (`setup`: their training size, or each frame at its own size for
                native-resolution weights), in tiles at their scale (`tile_scale`).
            conf: Score threshold (of the fused score with a `verifier`); iou: NMS IoU threshold;
                max_detections: kept per frame.
            batch_size: Frames per backbone batch and clips per temporal batch.
            classes: Report only these classes, by name (`["drone"]`) or index (None: all).
            augment: Horizontal-flip test-time augmentation (`inference.flip_tta`; twice the compute).
            tile_scale: See frames at this many source pixels per input pixel: a frame larger than the
                input at that scale is run as overlapping input-sized tiles, each a video of its own,
                plus the whole frame as without tiling, merged (`inference.tiles`). `"auto"` (default):
                the scale the weights were trained at for the video's kind of camera (grey or colour,
                `setup.scales`; no tiling for weights that record none, or with `img_size`). None: no tiling.

        Returns:
            One `Detections` per frame, boxes in original-frame pixels.
        """
        if len(frames) == 0:
            return []
        if any(f.shape[:2] != frames[0].shape[:2] for f in frames):
            raise ValueError("all frames of one video must have the same size")
        settings = InferenceSettings(self.setup.input_size(img_size), conf, iou, max_detections, batch_size,
                                     self.cfg.class_indices(classes), augment)
        scale = choose_tile_scale(tile_option(tile_scale, img_size), self.setup, frames[0])
        grid = None if scale is None else plan_tiles(frames[0].shape[:2], scale, _tile_size(settings.img_size))
        runner = ClipRunner(self.model, settings, self.verifier)
        return score_video(runner, frames.__getitem__, frames[0].shape[:2], range(len(frames)), self.cfg.num_frames,
                           grid)[0]

    def stream_engine(self, img_size: int | None = None, conf: float = 0.25, iou: float = 0.45,
                      max_detections: int = 300, track: bool = False, cache_layers: bool = False,
                      classes: Sequence[int | str] | None = None, augment: bool = False,
                      track_low_conf: float | None = None, tile_scale: TileScale = AUTO,
                      camera_motion: bool = False
                      ) -> tuple[StreamingDetector | TiledStreamingDetector, ByteTracker | None]:
        """The streaming engine and tracker `stream` runs, built (and its options checked) at once.

        Raises:
            ConfigError: An option the model cannot run (`cache_layers` on a non-causal model, an unknown class,
                `tile_scale` for weights without one input size).
        """
        from .stream.engine import StreamingDetector
        from .stream.tiled import TiledStreamingDetector
        from .stream.tracker import ByteTracker

        if camera_motion and not track:
            raise ConfigError("camera_motion compensates tracks: it needs track=True")
        tracker = ByteTracker.for_threshold(conf, track_low_conf, camera_motion) if track else None
        size, indices = self.setup.input_size(img_size), self.cfg.class_indices(classes)

        def make(grid: TileGrid | None = None) -> StreamingDetector:  # the model letterboxes tiles of any size
            return StreamingDetector.from_model(self.model, cache_layers=cache_layers, img_size=size,
                                                conf=tracker.low if tracker else conf, iou=iou,
                                                max_detections=max_detections, classes=indices, augment=augment,
                                                verifier=self.verifier, num_streams=1 if grid is None else
                                                len(grid.windows), square=False)

        tile_scale = tile_option(tile_scale, img_size)
        if tile_scale is None or (tile_scale == AUTO and (self.setup.native_resolution or not self.setup.scales)):
            return make(), tracker
        _tile_size(size)
        return TiledStreamingDetector(make, tile_scale, iou, max_detections, self.setup), tracker

    def stream(self, source: str | int | Path | Iterable[np.ndarray], img_size: int | None = None, conf: float = 0.25,
               iou: float = 0.45, max_detections: int = 300, track: bool = False,
               cache_layers: bool = False, classes: Sequence[int | str] | None = None,
               augment: bool = False, track_low_conf: float | None = None,
               tile_scale: TileScale = AUTO, camera_motion: bool = False) -> Iterator[FrameResult]:
        """Detect frame by frame as frames arrive, each on its causal clip (`stream.engine.StreamingDetector`).

        The options are checked when `stream` is called, before any frame is read.

        Args:
            source: Video file, frame folder or glob, camera index, stream URL, or BGR frames.
            img_size, conf, iou, max_detections, classes, augment, tile_scale: As for `predict`; with
                `tile_scale` each tile is a stream of its own (`stream.tiled`).
            track: Link detections into tracks (`stream.tracker.ByteTracker`); results then carry track ids. Only
                detections scored at least `conf` are yielded; lower ones (down to min(0.1, conf)) still
                continue their tracks.
            cache_layers: Causal models: cache every temporal layer (faster, not the clip model exactly).
            track_low_conf: With `track`, also yield the low-score continuations of tracks scored at
                least this (at most `conf`); None yields only detections scored at least `conf`.
            camera_motion: With `track`, move the predicted tracks with the camera's own motion,
                estimated from the frames (`stream.camera_motion`; BoT-SORT's compensation).

        Yields:
            One `stream.engine.FrameResult` per frame, boxes in original-frame pixels.
        """
        engine, tracker = self.stream_engine(img_size, conf, iou, max_detections, track, cache_layers, classes,
                                             augment, track_low_conf, tile_scale, camera_motion)
        return _stream(engine, source, tracker, track_low_conf)


def _tile_size(img_size: int | None) -> int:
    """The side of a tile: the network input's (tiles need weights that run at one input size)."""
    if img_size is None:
        raise ConfigError("tiling needs an input size: these weights run each frame at its own size; give img_size")
    return img_size


def _stream(engine: StreamingDetector | TiledStreamingDetector, source: str | int | Path | Iterable[np.ndarray],
            tracker: ByteTracker | None, track_low_conf: float | None) -> Iterator[FrameResult]:
    """`stream.engine.stream_frames` over `source`, opened here and closed at the end."""
    from .stream.engine import stream_frames
    from .stream.sources import open_source

    with open_source(source) as frames:
        yield from stream_frames(engine, frames, tracker, track_low_conf)
