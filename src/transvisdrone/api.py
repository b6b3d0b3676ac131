"""The Python API: `Detector` wraps a model with preprocessing, clip assembly and postprocessing."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from .config import ModelConfig
from .data.clips import clip_indices
from .data.letterbox import Letterbox, apply_letterbox, letterbox_params
from .errors import ConfigError
from .flip_augment import merge_mirrors, with_mirrors
from .models import TransVisDrone, build_model
from .postprocess import Detections, postprocess
from .verifier import ClipVerifier, load_verifier, shipped_verifier, verify
from .weights import model_from_weights, save_weights, shipped_weights

if TYPE_CHECKING:
    from .stream import FrameResult


def frame_to_tensor(frame: np.ndarray, box: Letterbox) -> torch.Tensor:
    """One BGR (H, W, 3) or grey (H, W) uint8 frame -> letterboxed RGB Tensor[3, H_in, W_in] in [0, 1]."""
    if frame.ndim == 2:
        frame = np.repeat(frame[:, :, None], 3, axis=2)
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 (BGR) or H x W (grey) frame, got shape {frame.shape}")
    image = apply_letterbox(np.ascontiguousarray(frame), box)[:, :, ::-1]  # BGR -> RGB
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float().div_(255.0)


class Detector:
    """A ready-to-use drone detector.

    Example:
        >>> det = Detector.from_config(ModelConfig.preset("n", num_frames=3))
        >>> results = det.predict(list_of_bgr_frames)   # one `Detections` per frame

    Attributes:
        verifier: A `verifier.ClipVerifier` that rescores every detection from crops of the frames
            themselves, or None (the detector alone); it sees the last of the model's clip frames.
    """

    def __init__(self, model: TransVisDrone, device: str | torch.device = "cpu",
                 verifier: ClipVerifier | None = None) -> None:
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.dtype = next(model.parameters()).dtype  # frames go in as the weights are (fp32, fp16, bf16)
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
                     verifier: str | Path | None = None) -> Detector:
        """Load a safetensors weights file written by this package (its config travels inside);
        with no path, the weights shipped with the package (`weights.shipped_weights`) and the
        verifier trained on their detections (`verifier.shipped_verifier`). `verifier` names a
        verifier file (`verifier.save_verifier`); set the `verifier` attribute to None to run the
        detector alone."""
        if path is None and verifier is None:
            verifier = shipped_verifier()
        checker = load_verifier(verifier) if verifier is not None else None
        return cls(model_from_weights(path or shipped_weights()), device, checker)

    def save(self, path: str | Path) -> None:
        """Write the weights and config to a safetensors file."""
        save_weights(self.model, path)

    @torch.inference_mode()
    def predict(self, frames: Sequence[np.ndarray] | np.ndarray, img_size: int | None = 640, conf: float = 0.25,
                iou: float = 0.45, max_detections: int = 300, batch_size: int = 8,
                classes: Sequence[int | str] | None = None, augment: bool = False) -> list[Detections]:
        """Detect in consecutive frames of one video; frame f is scored on the causal clip ending at f.

        Each frame's backbone + neck features are computed once and reused by every clip it is in.

        Args:
            frames: Consecutive frames, each (H, W, 3) BGR uint8 as OpenCV reads them, or (H, W) grey.
            img_size: Longer side of the network input, in pixels; None runs the frames at their own
                size (for weights trained on native windows: `weights.default_img_size`).
            conf: Score threshold (of the fused score with a `verifier`); iou: NMS IoU threshold;
                max_detections: kept per frame.
            batch_size: Frames per backbone batch and clips per temporal batch.
            classes: Report only these classes, by name (`["drone"]`) or index (None: all).
            augment: Horizontal-flip test-time augmentation (`flip_augment`; twice the compute).

        Returns:
            One `Detections` per frame, boxes in original-frame pixels.
        """
        if len(frames) == 0:
            return []
        indices = self.cfg.class_indices(classes)
        box = letterbox_params(frames[0].shape[:2], img_size, max(self.cfg.strides), square=False)
        feats = self._features(frames, box, batch_size, augment)  # per level [V, N, C, H, W]
        results: list[Detections] = []
        t = self.cfg.num_frames
        for start in range(0, len(frames), batch_size):
            ends = range(start, min(start + batch_size, len(frames)))
            index = torch.tensor([clip_indices(f, t) for f in ends], device=self.device).flatten()  # B*T
            mixed = self.model.mix([level[:, index].flatten(0, 1) for level in feats])  # per level [V*B*T, C, H, W]
            last = [level.view(-1, t, *level.shape[1:])[:, -1] for level in mixed]  # V*B,C,H,W
            raw = self.model.head(last)
            if augment:
                raw = merge_mirrors(raw)
            results += postprocess(raw, self.model.head.anchors, self.cfg.strides, [box] * len(ends), conf, iou,
                                   max_detections, indices)
        if self.verifier is not None:
            results = [verify(self.verifier, [frames[i] for i in clip_indices(f, t)], det, conf)
                       for f, det in enumerate(results)]
        return results

    def stream(self, source: str | int | Path | Iterable[np.ndarray], img_size: int | None = 640, conf: float = 0.25,
               iou: float = 0.45, max_detections: int = 300, track: bool = False,
               cache_layers: bool = False, classes: Sequence[int | str] | None = None,
               augment: bool = False) -> Iterator[FrameResult]:
        """Detect frame by frame as frames arrive, each on its causal clip (`stream.StreamingDetector`).

        Args:
            source: Video file, frame folder or glob, camera index, stream URL, or BGR frames.
            img_size, conf, iou, max_detections, classes, augment: As for `predict`.
            track: Link detections into tracks (`track.ByteTracker`); results then carry track ids.
            cache_layers: Causal models: cache every temporal layer (faster, not the clip model exactly).

        Yields:
            One `stream.FrameResult` per frame, boxes in original-frame pixels.
        """
        from .sources import open_source
        from .stream import StreamingDetector, stream_frames
        from .track import ByteTracker

        tracker = ByteTracker.for_threshold(conf) if track else None
        engine = StreamingDetector.from_model(self.model, cache_layers=cache_layers, img_size=img_size,
                                              conf=tracker.low if tracker else conf, iou=iou,
                                              max_detections=max_detections, classes=self.cfg.class_indices(classes),
                                              augment=augment, verifier=self.verifier)
        with open_source(source) as frames:
            yield from stream_frames(engine, frames, tracker)

    def _features(self, frames: Sequence[np.ndarray], box: Letterbox, batch_size: int,
                  augment: bool) -> list[torch.Tensor]:
        """Backbone + neck features of every frame, per level Tensor[V, N, C, H, W] of V views (the
        frames; with `augment` also their mirror images)."""
        views = 2 if augment else 1
        parts: list[list[torch.Tensor]] = []
        for start in range(0, len(frames), batch_size):
            chunk = frames[start:start + batch_size]
            if any(f.shape[:2] != frames[0].shape[:2] for f in chunk):
                raise ValueError("all frames of one video must have the same size")
            batch = torch.stack([frame_to_tensor(f, box) for f in chunk]).to(self.device, self.dtype)
            parts.append(self.model.extract(with_mirrors(batch) if augment else batch))
        return [torch.cat([p.view(views, -1, *p.shape[1:]) for p in level], dim=1)
                for level in zip(*parts, strict=True)]
