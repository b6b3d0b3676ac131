"""Throughput benchmark: frames per second and latency of the ways to run the detector on video.

Modes, all on the same synthetic frames at `img_size` x `img_size`, one result per frame:

- `yolov5`: the single-frame model of the same scale (T = 1), the baseline.
- `naive_sliding`: the clip model on each frame's whole causal clip (the authors' offline inference).
- `streaming`: the engine, clip-exact (`stream_cache.ExactLevelCache`).
- `streaming_causal`: the engine on a causal model, clip-exact.
- `streaming_causal_cached`: the engine on a causal model with every temporal layer cached.
- `non_overlapping`: the clip model on T new frames at once (the authors' real-time mode): a
  frame's result waits for the rest of its clip.
- `naive_sliding_kernels`, `non_overlapping_kernels`: the same two with the engine's window
  attention (`stream_temporal.all_frames_block`) in place of the model's, so that the ratios to
  streaming show what caching saves apart from the faster kernels.
- `onnxruntime`: the engine on the exported frame and temporal parts.
- `streaming_tdim<D>`: the engine on a model whose temporal blocks run at width D.

Modes run round-robin, one repeat of each in turn, so load changes on a shared machine hit all
alike; each figure is the median over repeats, after warm-up. Latency is the mean time from a
frame's arrival to its detections when frames arrive as fast as the mode processes them. The
process CPU time per frame (all threads) is reported too: on a machine shared with other work it
varies less than wall time.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode, sdpa_flop_count

from .api import frame_to_tensor
from .config import ModelConfig, TemporalConfig
from .data.letterbox import letterbox_params
from .models import TransVisDrone, build_model
from .postprocess import postprocess
from .stream import STAGES, StreamingDetector
from .stream_temporal import all_frames_block

MODES = ("yolov5", "naive_sliding", "naive_sliding_kernels", "streaming", "streaming_causal", "streaming_causal_cached",
         "non_overlapping", "non_overlapping_kernels", "onnxruntime")


@dataclass
class BenchConfig:
    """What to measure. `frames` per repeat is rounded up to a multiple of T."""

    scale: str = "s"
    num_frames: int = 5
    img_size: int = 640
    batch: int = 1
    device: str = "cpu"
    half: bool = False
    repeats: int = 5
    frames: int = 10
    warmup: int = 5
    temporal_dim: int | None = None
    modes: tuple[str, ...] = MODES
    seed: int = 0
    width_multiple: float | None = None  # overrides the scale's width (small test models)
    threads: int | None = None  # CPU threads for PyTorch and onnxruntime; None keeps PyTorch's default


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


@dataclass
class _Mode:
    """A benchmark mode: `step(frame)` feeds one frame to every stream; `frames_per_result` is 1 or T."""

    name: str
    step: Callable[[np.ndarray], None]
    timings: dict[str, float]
    frames_per_result: int = 1
    times: list[float] = field(default_factory=list)
    cpu_times: list[float] = field(default_factory=list)


class _Stages:
    """Seconds per stage, synchronising the device so GPU work is counted where it happens."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.timings = dict.fromkeys(STAGES, 0.0)

    def run(self, name: str, fn: Callable[[], object]) -> object:
        start = time.perf_counter()
        out = fn()
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        self.timings[name] += time.perf_counter() - start
        return out


def _build(cfg: BenchConfig, num_frames: int, causal: bool = False, temporal_dim: int | None = None) -> TransVisDrone:
    torch.manual_seed(cfg.seed)
    model = build_model(ModelConfig.preset(cfg.scale, num_frames=num_frames, width_multiple=cfg.width_multiple,
                                           temporal=TemporalConfig(causal=causal, temporal_dim=temporal_dim)))
    model = model.to(cfg.device).eval()
    return model.half() if cfg.half else model


def _engine_mode(name: str, engine: StreamingDetector, batch: int) -> _Mode:
    return _Mode(name, lambda frame: engine.update([frame] * batch), engine.timings)


def _clip_mode(name: str, model: TransVisDrone, cfg: BenchConfig, sliding: bool) -> _Mode:
    """The clip model: per frame on its sliding clip, or per T frames on the T new ones; names ending in
    `_kernels` run the temporal blocks with the engine's window attention."""
    if name.endswith("_kernels"):
        def mix(feats: list[torch.Tensor]) -> list[torch.Tensor]:
            return [all_frames_block(block, x) for block, x in zip(model.temporal, feats, strict=True)]
    else:
        mix = model.mix
    t, device = model.num_frames, torch.device(cfg.device)
    dtype = torch.float16 if cfg.half else torch.float32
    box = letterbox_params((cfg.img_size, cfg.img_size), cfg.img_size, max(model.strides))
    stages, recent = _Stages(device), []

    @torch.inference_mode()
    def step(frame: np.ndarray) -> None:
        x = stages.run("preprocess", lambda: frame_to_tensor(frame, box)[None].expand(cfg.batch, -1, -1, -1)
                       .to(device, dtype))
        recent.append(x)
        if sliding:
            while len(recent) < t:  # start of the stream: the first frame repeated
                recent.insert(0, recent[0])
            del recent[:-t]
        elif len(recent) < t:
            return
        clip = torch.stack(recent, dim=1).flatten(0, 1)  # B*T,3,H,W
        feats = stages.run("backbone_neck", lambda: model.extract(clip))
        mixed = stages.run("temporal", lambda: mix(feats))
        raw = stages.run("head", lambda: model.head(mixed))
        keep = [r.view(cfg.batch, t, *r.shape[1:])[:, -1] if sliding else r for r in raw]
        count = cfg.batch if sliding else cfg.batch * t
        stages.run("nms", lambda: postprocess(keep, model.head.anchors, model.strides, [box] * count))
        if not sliding:
            recent.clear()

    return _Mode(name, step, stages.timings, 1 if sliding else t)


def _modes(cfg: BenchConfig, workdir: str) -> list[_Mode]:
    t, b = cfg.num_frames, cfg.batch
    kw = {"num_streams": b, "img_size": cfg.img_size, "square": True, "profile": True}
    model = _build(cfg, t)
    causal = _build(cfg, t, causal=True) if {"streaming_causal", "streaming_causal_cached"} & set(cfg.modes) else None
    makers: dict[str, Callable[[], _Mode]] = {
        "yolov5": lambda: _engine_mode("yolov5", StreamingDetector.from_model(_build(cfg, 1), **kw), b),
        "naive_sliding": lambda: _clip_mode("naive_sliding", model, cfg, sliding=True),
        "naive_sliding_kernels": lambda: _clip_mode("naive_sliding_kernels", model, cfg, sliding=True),
        "streaming": lambda: _engine_mode("streaming", StreamingDetector.from_model(model, **kw), b),
        "streaming_causal": lambda: _engine_mode("streaming_causal", StreamingDetector.from_model(causal, **kw), b),
        "streaming_causal_cached": lambda: _engine_mode(
            "streaming_causal_cached", StreamingDetector.from_model(causal, cache_layers=True, **kw), b),
        "non_overlapping": lambda: _clip_mode("non_overlapping", model, cfg, sliding=False),
        "non_overlapping_kernels": lambda: _clip_mode("non_overlapping_kernels", model, cfg, sliding=False),
        "onnxruntime": lambda: _onnx_mode(model, cfg, workdir, kw),
    }
    modes = [makers[name]() for name in cfg.modes]
    if cfg.temporal_dim:
        engine = StreamingDetector.from_model(_build(cfg, t, temporal_dim=cfg.temporal_dim), **kw)
        modes.append(_engine_mode(f"streaming_tdim{cfg.temporal_dim}", engine, b))
    return modes


def _onnx_mode(model: TransVisDrone, cfg: BenchConfig, workdir: str, kw: dict) -> _Mode:
    from .export import export_onnx
    from .stream_onnx import OnnxStreamBackend

    manifest = export_onnx(model, workdir, img_size=cfg.img_size, half=cfg.half, dynamic_batch=cfg.batch > 1)
    engine = StreamingDetector(OnnxStreamBackend(manifest, cfg.device, threads=torch.get_num_threads()), **kw)
    return _engine_mode("onnxruntime", engine, cfg.batch)


def _attention_flops(query_shape: torch.Size, key_shape: torch.Size, value_shape: torch.Size, *args: object,
                     **kwargs: object) -> int:
    return sdpa_flop_count(query_shape, key_shape, value_shape)


def _gflops(mode: _Mode, frame: np.ndarray, batch: int) -> float | None:
    """GFLOPs per stream-frame of `mode`, counted over one result's worth of steps (None outside PyTorch)."""
    # the counter has no formula for the CPU flash-attention kernel the engine's 4-D SDPA calls take
    cpu_flash = {torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _attention_flops}
    with FlopCounterMode(display=False, custom_mapping=cpu_flash) as counter:
        for _ in range(mode.frames_per_result):
            mode.step(frame)
    flops = counter.get_total_flops()
    return round(flops / 1e9 / mode.frames_per_result / batch, 3) if flops else None


def _summary(mode: _Mode, cfg: BenchConfig, frames_timed: int) -> dict[str, object]:
    per_repeat = [cfg.batch * cfg.frames / s for s in mode.times]
    fps = statistics.median(per_repeat)
    result_s = mode.frames_per_result * cfg.batch / fps  # compute time of one step that yields results
    wait = (mode.frames_per_result - 1) / 2 * result_s / mode.frames_per_result  # mean wait for the clip to fill
    split = {k: round(1e3 * v / (frames_timed * cfg.batch), 3) for k, v in mode.timings.items()}
    cpu_ms = 1e3 * statistics.median(mode.cpu_times) / (cfg.batch * cfg.frames)
    return {"fps": round(fps, 3), "latency_ms": round(1e3 * (result_s + wait), 2),
            "split_ms_per_frame": split, "fps_per_repeat": [round(v, 3) for v in per_repeat],
            "cpu_ms_per_frame": round(cpu_ms, 2)}


def run_benchmark(cfg: BenchConfig, log: Callable[[str], None] = print) -> dict[str, object]:
    """Measure every mode of `cfg`; returns the JSON-ready report (`modes`, `ratios`, `config`)."""
    threads = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        return _run(cfg, log)
    finally:
        torch.set_num_threads(threads)


def _run(cfg: BenchConfig, log: Callable[[str], None]) -> dict[str, object]:
    t = cfg.num_frames
    cfg.frames = -(-cfg.frames // t) * t
    frames = synthetic_frames(2 * t, cfg.img_size, cfg.seed)
    with tempfile.TemporaryDirectory() as workdir:
        modes = _modes(cfg, workdir)
        gflops = {}
        for mode in modes:
            for i in range(-(-cfg.warmup // t) * t):
                mode.step(frames[i % len(frames)])
            gflops[mode.name] = _gflops(mode, frames[0], cfg.batch)
            mode.timings.update(dict.fromkeys(mode.timings, 0.0))
        for r in range(cfg.repeats):
            for mode in modes:
                start, cpu = time.perf_counter(), time.process_time()
                for i in range(cfg.frames):
                    mode.step(frames[i % len(frames)])
                mode.times.append(time.perf_counter() - start)
                mode.cpu_times.append(time.process_time() - cpu)
            log(f"repeat {r + 1}/{cfg.repeats}: " + ", ".join(f"{m.name} {cfg.batch * cfg.frames / m.times[-1]:.2f}"
                                                             for m in modes) + " fps")
    report = {name: {**_summary(m, cfg, cfg.frames * cfg.repeats), "gflops_per_frame": gflops[name]}
              for name, m in ((m.name, m) for m in modes)}
    return {"config": {k: v for k, v in cfg.__dict__.items()}, "modes": report, "ratios": _ratios(report),
            "device": torch.cuda.get_device_name(cfg.device) if cfg.device.startswith("cuda") else "cpu",
            "torch": torch.__version__, "threads": torch.get_num_threads()}


def _ratios(modes: dict[str, dict]) -> dict[str, float]:
    """Throughput ratios the targets are stated in."""
    pairs = {"streaming/naive_sliding": ("streaming", "naive_sliding"),
             "streaming_causal_cached/non_overlapping": ("streaming_causal_cached", "non_overlapping"),
             "streaming_causal/non_overlapping": ("streaming_causal", "non_overlapping"),
             "streaming_causal/naive_sliding": ("streaming_causal", "naive_sliding"),
             "streaming/naive_sliding_kernels": ("streaming", "naive_sliding_kernels"),
             "streaming_causal_cached/non_overlapping_kernels": ("streaming_causal_cached", "non_overlapping_kernels"),
             "streaming_causal/non_overlapping_kernels": ("streaming_causal", "non_overlapping_kernels"),
             "onnxruntime/streaming": ("onnxruntime", "streaming")}
    pairs.update({f"{m}/yolov5": (m, "yolov5") for m in modes if m != "yolov5"})
    return {k: round(modes[a]["fps"] / modes[b]["fps"], 3) for k, (a, b) in pairs.items() if a in modes and b in modes}


def format_table(report: dict[str, object]) -> str:
    """The report as a fixed-width text table."""
    lines = [f"{'mode':<26}{'fps':>9}{'latency ms':>12}{'GFLOPs/fr':>11}{'x yolov5':>10}   split ms/frame "
             f"(backbone+neck / temporal / head / nms)"]
    base = report["modes"].get("yolov5", {}).get("fps")
    for name, m in report["modes"].items():
        s = m["split_ms_per_frame"]
        ratio = f"{m['fps'] / base:.3f}" if base else "-"
        flops = "-" if m["gflops_per_frame"] is None else f"{m['gflops_per_frame']:.2f}"
        lines.append(f"{name:<26}{m['fps']:>9.2f}{m['latency_ms']:>12.1f}{flops:>11}{ratio:>10}"
                     f"   {s['backbone_neck']:.1f} / {s['temporal']:.1f} / {s['head']:.1f} / {s['nms']:.1f}")
    lines += [f"{k}: {v:.3f}" for k, v in report["ratios"].items() if not k.endswith("/yolov5")]
    return "\n".join(lines)


def _rss_mb() -> float:
    """Resident set size of this process in MB (Linux /proc; elsewhere the peak from getrusage)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def rss_profile(cfg: BenchConfig, total: int, samples: int = 10) -> dict[str, list]:
    """Stream `total` synthetic frames through the clip-exact engine, tracker and a jsonl writer.

    Uses a low score threshold (0.001, at most 20 detections per frame) so the untrained model
    feeds the tracker and writer a steady churn of detections.

    Returns:
        `frames` and `rss_mb`: RSS after every `total // samples` frames (first sample after the first).
    """
    from .outputs import JsonlWriter
    from .sources import ArraySource
    from .stream import stream_frames
    from .track import ByteTracker

    model = _build(cfg, cfg.num_frames)
    engine = StreamingDetector.from_model(model, img_size=cfg.img_size, conf=0.001, max_detections=20)
    tracker = ByteTracker(high_threshold=0.0011, low_threshold=0.001, new_track_threshold=0.0012)
    frames = synthetic_frames(2 * cfg.num_frames, cfg.img_size, cfg.seed)
    every = max(1, total // samples)
    points: dict[str, list] = {"frames": [], "rss_mb": []}
    with tempfile.TemporaryDirectory() as workdir, JsonlWriter(Path(workdir) / "stream.jsonl", model.cfg.names) as out:
        source = ArraySource(frames[i % len(frames)] for i in range(total))
        for result in stream_frames(engine, source, tracker):
            out.write(result)
            if result.index == 0 or (result.index + 1) % every == 0:
                points["frames"].append(result.index + 1)
                points["rss_mb"].append(round(_rss_mb(), 2))
    return points
