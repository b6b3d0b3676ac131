"""The one clip runner: per-frame features in, detections of the scored frames out.

Every path that scores frames (`Detector.predict`, evaluation, the streaming engine, the benchmark)
runs these steps, in this order (paper Sec. III):

    frames --letterbox, frame_to_tensor, [mirrors]--> backbone + neck per frame (`ClipRunner.extract`)
           --gather each scored frame's causal clip--> temporal blocks for the newest frame
           (`TemporalPath`) --> head --> [merge mirrors] --> decode + NMS (`decode`) --> [verifier] (`verify_all`)

A frame's features are computed once and reused by every clip it is in. Where only the newest
frame of a clip is scored, the temporal blocks run their last layer for that frame alone
(`models.newest_frame.newest_frame_block`); `AllFrames` runs the clip model's full pass instead (the
authors' offline inference, kept for comparisons).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch import nn

from ..data.letterbox import Letterbox, apply_letterbox
from ..errors import ConfigError
from ..models import TransVisDrone
from ..models.newest_frame import BlockPlan, all_frames_block, newest_frame_block, plan_block
from ..models.verifier import ClipVerifier
from .flip_tta import merge_mirrors, with_mirrors
from .postprocess import Detections, postprocess
from .raw_decoding import RawDecoder, raw_decoder
from .verify import verify_clips


@dataclass(frozen=True)
class InferenceSettings:
    """How frames are scored.

    Attributes:
        img_size: Longer side of the network input in pixels; None runs each frame at its own size
            (padded to the stride, never resized), for weights trained on native windows.
        conf: Score threshold (of the fused score with a verifier); iou: NMS IoU threshold.
        max_detections: Detections kept per frame.
        batch_size: Frames per backbone batch and clips per temporal batch.
        classes: Report only these class indices (None: all).
        augment: Horizontal-flip test-time augmentation (`inference.flip_tta`; twice the compute).
        tile_scale: Source pixels per input pixel at which a frame larger than the input runs as
            tiles plus the whole frame (`inference.tiles`), `"auto"` for the weights' scale of the
            video's kind of camera (`inference.scale_choice`); None: every frame whole. The runner
            itself scores whole inputs: evaluation cuts the tiles (`inference.video_scoring`).
    """

    img_size: int | None = 640
    conf: float = 0.25
    iou: float = 0.45
    max_detections: int = 300
    batch_size: int = 8
    classes: tuple[int, ...] | None = None
    augment: bool = False
    tile_scale: float | str | None = None


def frame_to_tensor(frame: np.ndarray, box: Letterbox) -> torch.Tensor:
    """One BGR (H, W, 3) or grey (H, W) uint8 frame -> letterboxed RGB Tensor[3, H_in, W_in] in [0, 1]."""
    if frame.ndim == 2:
        frame = np.repeat(frame[:, :, None], 3, axis=2)
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 (BGR) or H x W (grey) frame, got shape {frame.shape}")
    image = apply_letterbox(np.ascontiguousarray(frame), box)[:, :, ::-1]  # BGR -> RGB
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float().div_(255.0)


class TemporalPath(Protocol):
    """The temporal blocks of a batch of clips: per level Tensor[B, T, C, H, W] -> the scored frames'
    features, per level Tensor[B, K, C, H, W] (K = 1: the newest frame; K = T: every frame)."""

    def __call__(self, model: TransVisDrone, clips: list[torch.Tensor]) -> list[torch.Tensor]: ...


class NewestFrame:
    """The newest frame of each clip only: the last Swin layer for its queries alone (the default).

    Models whose temporal window is shorter than the clip fall back to the full clip pass.
    """

    def __init__(self) -> None:
        self.plans: dict[tuple, BlockPlan | None] = {}  # None: the temporal window is shorter than the clip

    def __call__(self, model: TransVisDrone, clips: list[torch.Tensor]) -> list[torch.Tensor]:
        if model.temporal is None:
            return [x[:, -1:] for x in clips]
        plans = [self._plan(level, block, x) for level, (block, x) in enumerate(zip(model.temporal, clips,
                                                                                    strict=True))]
        if None in plans:
            return [x[:, -1:] for x in AllFrames()(model, clips)]
        return [newest_frame_block(block, x, plan)[:, None]
                for block, x, plan in zip(model.temporal, clips, plans, strict=True)]

    def _plan(self, level: int, block: nn.Module, x: torch.Tensor) -> BlockPlan | None:
        key = (level, *x.shape[-2:], x.device, x.dtype)
        if key not in self.plans:
            try:
                self.plans[key] = plan_block(block, *x.shape[-2:], x.device, x.dtype)
            except ConfigError:
                self.plans[key] = None
        return self.plans[key]


@dataclass(frozen=True)
class AllFrames:
    """The clip model's full pass over every frame (`kernels`: with the engine's window attention,
    `models.newest_frame.all_frames_block`, instead of the model's)."""

    kernels: bool = False

    def __call__(self, model: TransVisDrone, clips: list[torch.Tensor]) -> list[torch.Tensor]:
        b, t = clips[0].shape[:2]
        flat = [x.flatten(0, 1) for x in clips]  # B,T,C,H,W -> B*T,C,H,W
        if self.kernels and model.temporal is not None:
            mixed = [all_frames_block(block, x) for block, x in zip(model.temporal, flat, strict=True)]
        else:
            mixed = model.mix(flat)
        return [x.view(b, t, *x.shape[1:]) for x in mixed]


def decode(raw: list[torch.Tensor], decoder: RawDecoder, boxes: Sequence[Letterbox],
           settings: InferenceSettings) -> list[Detections]:
    """Raw head outputs -> detections: mirror views merged, decoded, NMS, letterbox undone.

    Args:
        raw: Per level Tensor[V*N, A, H_l, W_l, K]: N scored frames (then their N mirror images
            with `settings.augment`).
        decoder: The head's (`raw_decoding.raw_decoder`).
        boxes: The letterbox of each of the N frames.
    """
    if settings.augment:
        raw = merge_mirrors(raw, decoder.mirror)
    return postprocess(raw, decoder, list(boxes), settings.conf, settings.iou, settings.max_detections,
                       settings.classes)


def verify_all(verifier: ClipVerifier | None, detections: list[Detections],
               clip_images: Sequence[Sequence[np.ndarray]] | None, conf: float) -> list[Detections]:
    """Each frame's detections rescored by `verifier` from crops of its clip's frames, `clip_images`
    (oldest first, at the resolution the boxes are in); unchanged without a verifier."""
    if verifier is None:
        return detections
    return verify_clips(verifier, clip_images, detections, conf)


class ClipRunner:
    """A model (and optional verifier) with its settings, scoring frames on their causal clips.

    Args:
        model: The detector (eval mode); frames go to its device and dtype.
        settings: Input size, thresholds, batch size, classes, flip TTA.
        verifier: Rescores every detection from crops of the clip's frames, or None.
        temporal: How the temporal blocks run (default `NewestFrame`).
    """

    def __init__(self, model: TransVisDrone, settings: InferenceSettings, verifier: ClipVerifier | None = None,
                 temporal: TemporalPath | None = None) -> None:
        self.model, self.settings, self.verifier = model, settings, verifier
        self.temporal = temporal or NewestFrame()
        param = next(model.parameters())
        self.device, self.dtype = param.device, param.dtype
        self.decoder = raw_decoder(model.cfg, self.device)

    @property
    def views(self) -> int:
        """Views per frame: 2 with flip TTA (the frame and its mirror image), else 1."""
        return 2 if self.settings.augment else 1

    def extract(self, frames: Sequence[np.ndarray], box: Letterbox) -> list[torch.Tensor]:
        """Backbone + neck of N frames of one size -> per level Tensor[V, N, C, H, W] (V views, view-major)."""
        batch = torch.stack([frame_to_tensor(f, box) for f in frames]).to(self.device, self.dtype)
        if self.settings.augment:
            batch = with_mirrors(batch)
        return [x.view(self.views, len(frames), *x.shape[1:]) for x in self.model.extract(batch)]

    def detect(self, clips: list[torch.Tensor], boxes: Sequence[Letterbox],
               clip_images: Sequence[Sequence[np.ndarray]] | None = None) -> list[Detections]:
        """Detections of the newest frame of B clips.

        Args:
            clips: Per level Tensor[V, B, T, C, H, W], the features of each clip's frames, oldest first.
            boxes: The letterbox of each clip's frames (B of them).
            clip_images: Each clip's frames, for the verifier (None without one).
        """
        mixed = self.temporal(self.model, [x.flatten(0, 1) for x in clips])  # per level [V*B, K, C, H, W]
        raw = self.model.head([x[:, -1] for x in mixed])
        detections = decode(raw, self.decoder, boxes, self.settings)
        return verify_all(self.verifier, detections, clip_images, self.settings.conf)
