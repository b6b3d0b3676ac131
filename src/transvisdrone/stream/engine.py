"""The streaming engine: per new frame one backbone+neck pass, the temporal blocks over the cached
features of the last T frames, and the head for the newest frame only (DESIGN.md, "Streaming").

Several streams (cameras) are batched: `update` takes one new frame per stream and runs them in
one forward. The start of a stream repeats its first frame, as `causal_clip` does, so frame f is
scored on the same clip as in training and evaluation. With a `models.verifier.ClipVerifier`, each
stream's last T frames are kept and every detection is rescored from crops of them.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import torch

from ..data.letterbox import Letterbox, letterbox_params
from ..errors import ConfigError, DataError
from ..inference.clip_runner import InferenceSettings, decode, frame_to_tensor, verify_all
from ..inference.flip_tta import with_mirrors
from ..inference.postprocess import Detections
from ..inference.raw_decoding import RawDecoder, raw_decoder
from ..inference.stage_timer import STAGES, StageTimer
from ..models import TransVisDrone
from ..models.verifier import ClipVerifier
from .caches import ExactLevelCache, LayerLevelCache

if TYPE_CHECKING:
    from .sources import SourceFrame
    from .tracker import ByteTracker



class StreamBackend(Protocol):
    """The three stages the engine runs per step, on Tensor[S, 3, H, W] frames of S streams."""

    num_frames: int
    strides: tuple[int, ...]
    decoder: RawDecoder
    device: torch.device
    dtype: torch.dtype
    input_size: tuple[int, int] | None  # fixed network input (exported graphs), None = any

    def extract(self, frames: torch.Tensor) -> list[torch.Tensor]: ...

    def mix(self, feats: list[torch.Tensor], fresh: torch.Tensor) -> list[torch.Tensor]: ...

    def head(self, feats: list[torch.Tensor]) -> list[torch.Tensor]: ...

    def reset(self) -> None: ...


class TorchStreamBackend:
    """A PyTorch `TransVisDrone` with per-level temporal caches.

    Args:
        model: The detector; put in eval mode. Its parameters' dtype (fp32 or fp16) is used.
        cache_layers: Cache every temporal layer (causal models; a sliding window over the stream,
            not identical to the clip model beyond the first layer, see `stream_cache`). Default:
            clip-exact.
        stride: Frame step inside a clip (as the clip sampler's `stride`).
    """

    input_size = None

    def __init__(self, model: TransVisDrone, cache_layers: bool = False, stride: int = 1) -> None:
        self.model = model.eval()
        param = next(model.parameters())
        self.device, self.dtype = param.device, param.dtype
        self.num_frames, self.strides = model.num_frames, model.strides
        self.decoder = raw_decoder(model.cfg, self.device)
        cache = LayerLevelCache if cache_layers else ExactLevelCache
        self.levels = [cache(block, stride) for block in model.temporal] if model.temporal is not None else []

    def extract(self, frames: torch.Tensor) -> list[torch.Tensor]:
        return self.model.extract(frames)

    def mix(self, feats: list[torch.Tensor], fresh: torch.Tensor) -> list[torch.Tensor]:
        if not self.levels:
            return feats
        return [level.step(x, fresh) for level, x in zip(self.levels, feats, strict=True)]

    def head(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        return self.model.head(feats)

    def reset(self) -> None:
        for level in self.levels:
            level.clear()


class StreamingDetector:
    """Frame-by-frame detection for one or several streams, each frame scored on its causal clip.

    Example:
        >>> engine = StreamingDetector.from_model(detector.model, img_size=640)
        >>> for frame in frames:             # BGR uint8, as OpenCV reads them
        ...     detections = engine(frame)   # `Detections` of this frame, no added latency

    Args:
        backend: `TorchStreamBackend`, or an export's (`export.onnx_backend.OnnxStreamBackend`,
            `export.openvino_backend.OpenVinoStreamBackend`).
        num_streams: Streams stepped together by `update`.
        img_size: Longer side of the network input in pixels (fixed by exported backends); None
            runs each stream at its frames' own size (weights trained on native windows).
            An exported backend runs only frames whose letterbox is its fixed input: other frames
            would give other detections than PyTorch (`export.onnx`), so they raise `ConfigError`.
        conf: Score threshold (of the fused score with a verifier); iou: NMS IoU threshold;
            max_detections: kept per frame.
        classes: Report only these class indices (None: all).
        square: Letterbox to img_size x img_size; default only for several streams (they are
            batched, so their inputs must agree).
        profile: Accumulate seconds per stage in `timings` (synchronising the device).
        augment: Horizontal-flip test-time augmentation (`inference.flip_tta`): the mirror images run as
            streams of their own, at twice the compute. PyTorch backend only.
        verifier: Rescore every detection from crops of the stream's last frames (`inference.verify.verify`).
    """

    tiling: str | None = None  # frames are not tiled (`stream.tiled.TiledStreamingDetector` tiles them)

    def __init__(self, backend: StreamBackend, num_streams: int = 1, img_size: int | None = 640, conf: float = 0.25,
                 iou: float = 0.45, max_detections: int = 300, square: bool | None = None,
                 profile: bool = False, classes: Collection[int] | None = None, augment: bool = False,
                 verifier: ClipVerifier | None = None) -> None:
        if augment and not isinstance(backend, TorchStreamBackend):
            raise ConfigError("augment (flip test-time augmentation) runs on the PyTorch backend only")
        if verifier is not None and verifier.cfg.num_frames > backend.num_frames:
            raise ConfigError(f"the verifier looks at clips of {verifier.cfg.num_frames} frames, more than the "
                              f"detector's {backend.num_frames}")
        self.backend = backend
        self.verifier = verifier
        self.augment = augment
        self.num_streams = num_streams
        if backend.input_size is not None:
            img_size = max(backend.input_size)
        self.img_size = img_size
        self.square = num_streams > 1 if square is None else square
        self.settings = InferenceSettings(img_size, conf, iou, max_detections, num_streams,
                                          None if classes is None else tuple(classes), augment)
        self.timer = StageTimer(backend.device, STAGES if verifier is None else (*STAGES, "verify"), profile)
        self.timings = self.timer.timings
        self.reset()

    @classmethod
    def from_model(cls, model: TransVisDrone, cache_layers: bool = False, stride: int = 1,
                   **kwargs: Any) -> StreamingDetector:
        """An engine on a PyTorch model; `kwargs` go to the constructor."""
        return cls(TorchStreamBackend(model, cache_layers, stride), **kwargs)

    def reset(self, stream: int | None = None) -> None:
        """Start over: all streams, or only `stream` (its next frame is a new first frame)."""
        if stream is None:
            self.backend.reset()
            self._boxes: list[Letterbox | None] = [None] * self.num_streams
            self._fresh = [True] * self.num_streams
            self._recent = [deque(maxlen=self.backend.num_frames) for _ in range(self.num_streams)]
        else:
            self._boxes[stream], self._fresh[stream] = None, True
            self._recent[stream].clear()

    def _letterbox(self, stream: int, frame: np.ndarray) -> Letterbox:
        box = self._boxes[stream]
        if box is None:
            box = letterbox_params(frame.shape[:2], self.img_size, max(self.backend.strides), square=self.square)
            self._check_fixed_input(frame, box)
            others = {b.input_size for b in self._boxes if b is not None}
            if others and box.input_size not in others:
                raise DataError(f"stream {stream}: a {frame.shape[1]}x{frame.shape[0]} frame gives a network input "
                                f"of {box.input_size}, other streams {sorted(others)}; use square=True to batch them")
            self._boxes[stream] = box
        elif frame.shape[:2] != box.orig_size:
            raise DataError(f"stream {stream}: frame of size {frame.shape[:2]} after frames of {box.orig_size}; "
                            f"reset the stream when its resolution changes")
        return box

    def _check_fixed_input(self, frame: np.ndarray, box: Letterbox) -> None:
        """Refuse a frame whose letterbox is not an exported backend's fixed input."""
        fixed = self.backend.input_size
        if fixed is None or tuple(box.input_size) == tuple(fixed):
            return
        (h, w), (in_h, in_w) = frame.shape[:2], box.input_size
        raise ConfigError(f"{w}x{h} frames run at a {in_w}x{in_h} input in PyTorch ({self.img_size} px), but this "
                          f"export's input is {fixed[1]}x{fixed[0]}, which would give other detections: export "
                          f"with --frame-size {w}x{h}")

    def input_size(self, stream: int = 0) -> tuple[int, int] | None:
        """(height, width) of the network input `stream` runs at, None before its first frame."""
        box = self._boxes[stream]
        return None if box is None else box.input_size

    @torch.inference_mode()
    def update(self, frames: Sequence[np.ndarray]) -> list[Detections]:
        """One new frame per stream, BGR (H, W, 3) or grey (H, W) uint8 -> its `Detections`, original pixels."""
        if len(frames) != self.num_streams:
            raise ValueError(f"expected one frame for each of {self.num_streams} streams, got {len(frames)}")
        with self.timer.stage("preprocess"):
            boxes = [self._letterbox(i, f) for i, f in enumerate(frames)]
            batch = torch.stack([frame_to_tensor(f, b) for f, b in zip(frames, boxes, strict=True)])
            batch = batch.to(self.backend.device, self.backend.dtype)
            fresh = torch.tensor(self._fresh, device=self.backend.device)
            if self.augment:  # the mirror images as streams num_streams .. 2 * num_streams - 1
                batch, fresh = with_mirrors(batch), torch.cat([fresh, fresh])
        self._fresh = [False] * self.num_streams
        with self.timer.stage("backbone_neck"):
            feats = self.backend.extract(batch)
        with self.timer.stage("temporal"):
            feats = self.backend.mix(feats, fresh)
        with self.timer.stage("head"):
            raw = self.backend.head(feats)
        with self.timer.stage("nms"):
            results = decode(raw, self.backend.decoder, boxes, self.settings)
        if self.verifier is None:
            return results
        with self.timer.stage("verify"):
            for recent, frame in zip(self._recent, frames, strict=True):
                recent.append(frame)
            return verify_all(self.verifier, results, self._recent, self.settings.conf)

    def __call__(self, frame: np.ndarray) -> Detections:
        """The next frame of a single-stream engine -> its `Detections`."""
        return self.update([frame])[0]

    def predict(self, frames: Iterable[np.ndarray]) -> list[Detections]:
        """All frames of one video, from its first frame (resets the engine): one `Detections` each.

        The same results as `Detector.predict` (the clip model on each frame's causal clip).
        """
        self.reset()
        return [self(frame) for frame in frames]


@dataclass
class FrameResult:
    """What the stream gives for one source frame.

    Attributes:
        index: Frame index in the source, 0-based (a live source's dropped frames leave gaps).
        name: The frame's name (image file name, or `<source>_<index>`), as AOT results need.
        detections: Boxes in original-frame pixels.
        track_ids: Array[D] int track id per detection when tracking, else None.
        image: The BGR frame itself (for drawing).
    """

    index: int
    name: str
    detections: Detections
    track_ids: np.ndarray | None
    image: np.ndarray


def stream_frames(engine: StreamingDetector, source: Iterable[SourceFrame], tracker: ByteTracker | None = None,
                  min_score: float | None = None) -> Iterator[FrameResult]:
    """Run a single-stream engine over a source of `stream.sources.SourceFrame`s, optionally tracking.

    Args:
        engine: Its `conf` should be the tracker's low threshold when tracking (ByteTrack keeps
            low-score detections that continue a track).
        source: An opened source (`stream.sources.open_source`), iterated once.
        tracker: A `stream.tracker.ByteTracker` or None.
        min_score: When tracking, the lowest score yielded; None: the tracker's high threshold (the
            user's `conf`). Detections below it still continue their tracks, unseen.
    """
    engine.reset()
    for item in source:
        detections = engine(item.image)
        track_ids = None
        if tracker is not None:
            detections, track_ids = tracker.update(detections, item.index, item.image)
            keep = detections.scores >= (tracker.high if min_score is None else min_score)
            detections = Detections(detections.boxes_xyxy[keep], detections.scores[keep], detections.classes[keep])
            track_ids = track_ids[keep]
        yield FrameResult(item.index, item.name, detections, track_ids, item.image)
