"""The benchmark's modes: each a way to run the detector on video, fed one frame at a time.

Modes, all on the same synthetic frames at `img_size` x `img_size`, one result per frame. With
`BenchConfig.weights` the modes of that file's architecture time its own weights; `yolov5`, the
causal modes and `streaming_tdim<D>` are other architectures, timed as fresh models of its scale.

- `yolov5`: the single-frame model of the same scale (T = 1), the baseline.
- `naive_sliding`: the clip model on each frame's whole causal clip (the authors' offline inference).
- `streaming`: the engine, clip-exact (`stream.caches.ExactLevelCache`).
- `streaming_uncached`: the same with only the features in the ring (as the exported temporal
  part works): what caching the first layer's q/k/v saves.
- `streaming_causal`: the engine on a causal model, clip-exact.
- `streaming_causal_cached`: the engine on a causal model with every temporal layer cached.
- `non_overlapping`: the clip model on T new frames at once (the authors' real-time mode): a
  frame's result waits for the rest of its clip.
- `naive_sliding_kernels`, `non_overlapping_kernels`: the same two with the engine's window
  attention (`models.newest_frame.all_frames_block`) in place of the model's, so that the ratios to
  streaming show what caching saves apart from the faster kernels.
- `onnxruntime`: the engine on the exported frame and temporal parts.
- `openvino`: the same export run by OpenVINO (CPU).
- `streaming_tdim<D>`: the engine on a model whose temporal blocks run at width D.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from ..config import ModelConfig, TemporalConfig
from ..data.letterbox import letterbox_params
from ..inference.clip_runner import AllFrames, InferenceSettings, decode, frame_to_tensor
from ..inference.raw_decoding import raw_decoder
from ..inference.stage_timer import StageTimer
from ..models import TransVisDrone, build_model
from ..models.newest_frame import newest_frame_block, plan_block
from ..stream.caches import Ring
from ..stream.engine import StreamingDetector, TorchStreamBackend
from .config import BenchConfig


def synthetic_frames(count: int, size: int, seed: int = 0) -> list[np.ndarray]:
    """BGR uint8 frames: textured sky with a few small dark squares moving across."""
    rng = np.random.default_rng(seed)
    base = (rng.normal(150, 20, (size, size, 3))).clip(0, 255).astype(np.uint8)
    frames = []
    for i in range(count):
        frame = base.copy()
        for k in range(3):
            x, y = (40 + 37 * k + 9 * i) % (size - 12), (60 + 53 * k + 4 * i) % (size - 12)
            frame[y:y + 8, x:x + 8] = 30
        frames.append(frame)
    return frames


class ModeUnavailable(Exception):
    """A mode this install or device cannot run; the message says why, and how to enable it."""


@dataclass
class Mode:
    """A benchmark mode: `step(frame)` feeds one frame to every stream; `frames_per_result` is 1 or T."""

    name: str
    step: Callable[[np.ndarray], None]
    timings: dict[str, float]
    frames_per_result: int = 1
    times: list[float] = field(default_factory=list)
    cpu_times: list[float] = field(default_factory=list)
    splits: list[dict[str, float]] = field(default_factory=list)  # seconds per stage, per repeat


def _timed(timer: StageTimer, stage: str, fn: Callable[[], object]) -> object:
    with timer.stage(stage):
        return fn()


def bench_model(cfg: BenchConfig, num_frames: int, causal: bool = False,
                temporal_dim: int | None = None) -> TransVisDrone:
    """The model of `cfg.weights` where its architecture is the one asked for, else a freshly initialised model
    of `cfg`'s scale (and, with weights, their config otherwise), on its device (fp16 with `half`)."""
    torch.manual_seed(cfg.seed)
    if cfg.weights is not None:
        from ..weights.format import model_from_weights

        model = model_from_weights(cfg.weights)
        own = model.cfg.temporal
        if (num_frames, causal, temporal_dim) != (model.num_frames, own.causal, None):
            model = build_model(replace(model.cfg, num_frames=num_frames, temporal=replace(
                own, causal=causal, temporal_dim=temporal_dim or own.temporal_dim)))
    else:
        model = build_model(ModelConfig.preset(cfg.scale, num_frames=num_frames, width_multiple=cfg.width_multiple,
                                               temporal=TemporalConfig(causal=causal, temporal_dim=temporal_dim)))
    model = model.to(cfg.device).eval()
    return model.half() if cfg.half else model


class _FeatureRingBackend(TorchStreamBackend):
    """The clip-exact step without the first-layer q/k/v cache: rings of features only."""

    def __init__(self, model: TransVisDrone) -> None:
        super().__init__(model)
        self.rings = [Ring(model.num_frames) for _ in model.temporal]
        self.plans: list = []

    def mix(self, feats: list[torch.Tensor], fresh: torch.Tensor) -> list[torch.Tensor]:
        if not self.plans:
            self.plans = [plan_block(b, *x.shape[-2:], x.device, x.dtype)
                          for b, x in zip(self.model.temporal, feats, strict=True)]
        out = []
        for block, ring, plan, x in zip(self.model.temporal, self.rings, self.plans, feats, strict=True):
            ring.push(x, fresh)
            out.append(newest_frame_block(block, ring.window(), plan))
        return out

    def reset(self) -> None:
        for ring in self.rings:
            ring.clear()


def _engine_mode(name: str, engine: StreamingDetector, batch: int) -> Mode:
    return Mode(name, lambda frame: engine.update([frame] * batch), engine.timings)


def _clip_mode(name: str, model: TransVisDrone, cfg: BenchConfig, sliding: bool, temporal: AllFrames) -> Mode:
    """The clip model, whole clips through backbone, neck and `temporal`: per frame on its sliding clip
    (`sliding`), or per T frames on the T new ones (every frame of the clip scored)."""
    t, device = model.num_frames, torch.device(cfg.device)
    dtype = torch.float16 if cfg.half else torch.float32
    box = letterbox_params((cfg.img_size, cfg.img_size), cfg.img_size, max(model.strides))
    settings = InferenceSettings(cfg.img_size)
    decoder = raw_decoder(model.cfg, device)
    stages, recent = StageTimer(device), []

    @torch.inference_mode()
    def step(frame: np.ndarray) -> None:
        x = _timed(stages, "preprocess", lambda: frame_to_tensor(frame, box)[None].expand(cfg.batch, -1, -1, -1)
                       .to(device, dtype))
        recent.append(x)
        if sliding:
            while len(recent) < t:  # start of the stream: the first frame repeated
                recent.insert(0, recent[0])
            del recent[:-t]
        elif len(recent) < t:
            return
        clip = torch.stack(recent, dim=1).flatten(0, 1)  # B*T,3,H,W
        feats = _timed(stages, "backbone_neck",
                       lambda: [f.view(cfg.batch, t, *f.shape[1:]) for f in model.extract(clip)])
        mixed = _timed(stages, "temporal", lambda: temporal(model, feats))  # per level [B, T, C, H, W]
        kept = [m[:, -1] if sliding else m.flatten(0, 1) for m in mixed]
        raw = _timed(stages, "head", lambda: model.head(kept))
        count = cfg.batch if sliding else cfg.batch * t
        _timed(stages, "nms", lambda: decode(raw, decoder, [box] * count, settings))
        if not sliding:
            recent.clear()

    return Mode(name, step, stages.timings, 1 if sliding else t)


def build_modes(cfg: BenchConfig, workdir: str) -> tuple[list[Mode], dict[str, str]]:
    """The modes `cfg` names (plus `streaming_tdim<D>` with `temporal_dim`) that this machine can run, and
    {name: why not} for those it cannot; `workdir` takes ONNX files."""
    t, b = cfg.num_frames, cfg.batch
    kw = {"num_streams": b, "img_size": cfg.img_size, "square": True, "profile": True}
    model = bench_model(cfg, t)
    causal = bench_model(cfg, t, causal=True) if {"streaming_causal", "streaming_causal_cached"} & set(cfg.modes) \
        else None
    makers: dict[str, Callable[[], Mode]] = {
        "yolov5": lambda: _engine_mode("yolov5", StreamingDetector.from_model(bench_model(cfg, 1), **kw), b),
        "naive_sliding": lambda: _clip_mode("naive_sliding", model, cfg, True, AllFrames()),
        "naive_sliding_kernels": lambda: _clip_mode("naive_sliding_kernels", model, cfg, True, AllFrames(kernels=True)),
        "streaming": lambda: _engine_mode("streaming", StreamingDetector.from_model(model, **kw), b),
        "streaming_uncached": lambda: _engine_mode("streaming_uncached",
                                                   StreamingDetector(_FeatureRingBackend(model), **kw), b),
        "streaming_causal": lambda: _engine_mode("streaming_causal", StreamingDetector.from_model(causal, **kw), b),
        "streaming_causal_cached": lambda: _engine_mode(
            "streaming_causal_cached", StreamingDetector.from_model(causal, cache_layers=True, **kw), b),
        "non_overlapping": lambda: _clip_mode("non_overlapping", model, cfg, False, AllFrames()),
        "non_overlapping_kernels": lambda: _clip_mode("non_overlapping_kernels", model, cfg, False,
                                                      AllFrames(kernels=True)),
        "onnxruntime": lambda: _onnx_mode(model, cfg, workdir, kw),
        "openvino": lambda: _openvino_mode(model, cfg, workdir, kw),
    }
    modes, skipped = [], {}
    for name in cfg.modes:
        try:
            modes.append(makers[name]())
        except ModeUnavailable as why:
            skipped[name] = str(why)
    if cfg.temporal_dim:
        engine = StreamingDetector.from_model(bench_model(cfg, t, temporal_dim=cfg.temporal_dim), **kw)
        modes.append(_engine_mode(f"streaming_tdim{cfg.temporal_dim}", engine, b))
    return modes, skipped


def _export(model: TransVisDrone, cfg: BenchConfig, workdir: str) -> Path:
    """The ONNX export of `model` in `workdir`, written by the first mode that runs one; `ModeUnavailable`
    without the export extra (the export checks its graphs with onnxruntime)."""
    try:
        import onnx  # noqa: F401  (the export writes the graphs with it)
        import onnxruntime  # noqa: F401
    except ImportError as err:
        raise ModeUnavailable(f"{err.name} is not installed (pip install 'transvisdrone[export]')") from None
    from ..export.onnx import export_onnx

    manifest = Path(workdir) / "model.onnx.json"
    if manifest.is_file():
        return manifest
    return export_onnx(model, workdir, img_size=cfg.img_size, half=cfg.half, dynamic_batch=cfg.batch > 1)


def _onnx_mode(model: TransVisDrone, cfg: BenchConfig, workdir: str, kw: dict) -> Mode:
    """The onnxruntime mode; `ModeUnavailable` without the export extra or a provider for the device."""
    try:
        import onnxruntime as ort
    except ImportError:
        raise ModeUnavailable("onnxruntime is not installed (pip install 'transvisdrone[export]')") from None
    from ..export.onnx_backend import OnnxStreamBackend

    if cfg.device.startswith("cuda") and "CUDAExecutionProvider" not in ort.get_available_providers():
        raise ModeUnavailable(f"onnxruntime has no CUDA provider for {cfg.device} (pip install onnxruntime-gpu)")

    manifest = _export(model, cfg, workdir)
    engine = StreamingDetector(OnnxStreamBackend(manifest, cfg.device, threads=torch.get_num_threads()), **kw)
    return _engine_mode("onnxruntime", engine, cfg.batch)


def _openvino_mode(model: TransVisDrone, cfg: BenchConfig, workdir: str, kw: dict) -> Mode:
    """The OpenVINO mode (CPU); `ModeUnavailable` without the openvino extra or on another device."""
    if cfg.device != "cpu":
        raise ModeUnavailable(f"OpenVINO runs on the CPU here, not {cfg.device}")
    try:
        import openvino  # noqa: F401
    except ImportError:
        raise ModeUnavailable("openvino is not installed (pip install 'transvisdrone[openvino]')") from None
    from ..export.openvino_backend import OpenVinoStreamBackend

    engine = StreamingDetector(OpenVinoStreamBackend(_export(model, cfg, workdir), threads=torch.get_num_threads()),
                               **kw)
    return _engine_mode("openvino", engine, cfg.batch)
