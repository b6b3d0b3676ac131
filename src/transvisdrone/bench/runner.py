"""Throughput benchmark: frames per second and latency of the ways to run the detector on video
(`bench_modes` lists them).

Modes run round-robin, one repeat of each in turn, so load changes on a shared machine hit all
alike; each figure (throughput, CPU time, each stage of the time split) is the median over
repeats, after warm-up. Latency is the mean time from a
frame's arrival to its detections when frames arrive as fast as the mode processes them. The
process CPU time per frame (all threads) is reported too: on a machine shared with other work it
varies less than wall time.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode, sdpa_flop_count
from tqdm import tqdm

from ..stream.engine import StreamingDetector
from .config import BenchConfig
from .modes import Mode, bench_model, build_modes, synthetic_frames

__all__ = ["BenchConfig", "format_table", "rss_profile", "run_benchmark"]


def _attention_flops(query_shape: torch.Size, key_shape: torch.Size, value_shape: torch.Size, *args: object,
                     **kwargs: object) -> int:
    return sdpa_flop_count(query_shape, key_shape, value_shape)


def _gflops(mode: Mode, frame: np.ndarray, batch: int) -> float | None:
    """GFLOPs per stream-frame of `mode`, counted over one result's worth of steps (None outside PyTorch)."""
    # the counter has no formula for the CPU flash-attention kernel the engine's 4-D SDPA calls take
    cpu_flash = {torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _attention_flops}
    with FlopCounterMode(display=False, custom_mapping=cpu_flash) as counter:
        for _ in range(mode.frames_per_result):
            mode.step(frame)
    flops = counter.get_total_flops()
    return round(flops / 1e9 / mode.frames_per_result / batch, 3) if flops else None


def _summary(mode: Mode, cfg: BenchConfig) -> dict[str, object]:
    per_repeat = [cfg.batch * cfg.frames / s for s in mode.times]
    fps = statistics.median(per_repeat)
    result_s = mode.frames_per_result * cfg.batch / fps  # compute time of one step that yields results
    wait = (mode.frames_per_result - 1) / 2 * result_s / mode.frames_per_result  # mean wait for the clip to fill
    split = {k: round(1e3 * statistics.median(r[k] for r in mode.splits) / (cfg.frames * cfg.batch), 3)
             for k in mode.timings}
    cpu_ms = 1e3 * statistics.median(mode.cpu_times) / (cfg.batch * cfg.frames)
    return {"fps": round(fps, 3), "latency_ms": round(1e3 * (result_s + wait), 2),
            "split_ms_per_frame": split, "fps_per_repeat": [round(v, 3) for v in per_repeat],
            "cpu_ms_per_frame": round(cpu_ms, 2)}


def run_benchmark(cfg: BenchConfig, log: Callable[[str], None] = print, progress: bool = False) -> dict[str, object]:
    """Measure every mode of `cfg`, with a progress bar over the frames fed to the modes where `progress`;
    returns the JSON-ready report (`modes`, `ratios`, `config`)."""
    threads = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        return _run(cfg, log, progress)
    finally:
        torch.set_num_threads(threads)


def _run(cfg: BenchConfig, log: Callable[[str], None], progress: bool) -> dict[str, object]:
    t = cfg.num_frames
    cfg.frames, warmup = -(-cfg.frames // t) * t, -(-cfg.warmup // t) * t
    frames = synthetic_frames(2 * t, cfg.img_size, cfg.seed)
    with tempfile.TemporaryDirectory() as workdir:
        modes, skipped = build_modes(cfg, workdir)
        for name, why in skipped.items():
            log(f"{name} mode skipped: {why}")
        bar = tqdm(total=cfg.batch * len(modes) * (warmup + cfg.repeats * cfg.frames), unit="frame",
                   disable=not progress, file=sys.stderr)
        log(f"{len(modes)} modes x ({warmup} warm-up + {cfg.repeats} x {cfg.frames} timed frames) x {cfg.batch} "
            f"stream(s)")
        gflops, per_frame = {}, {}
        for mode in modes:
            start = time.perf_counter()
            for i in range(warmup):
                mode.step(frames[i % len(frames)])
                bar.update(cfg.batch)
            per_frame[mode.name] = (time.perf_counter() - start) / max(warmup, 1)
            gflops[mode.name] = _gflops(mode, frames[0], cfg.batch)
            mode.timings.update(dict.fromkeys(mode.timings, 0.0))
        with bar.external_write_mode(file=sys.stderr):
            seconds = cfg.repeats * cfg.frames * sum(per_frame.values())
            log(f"warm-up done; the timed repeats will take about {seconds:.0f} s (at the warm-up's pace)")
        for r in range(cfg.repeats):
            for mode in modes:
                before, start, cpu = dict(mode.timings), time.perf_counter(), time.process_time()
                for i in range(cfg.frames):
                    mode.step(frames[i % len(frames)])
                    bar.update(cfg.batch)
                mode.times.append(time.perf_counter() - start)
                mode.cpu_times.append(time.process_time() - cpu)
                mode.splits.append({k: v - before[k] for k, v in mode.timings.items()})
            with bar.external_write_mode(file=sys.stderr):
                log(f"repeat {r + 1}/{cfg.repeats}: " + ", ".join(f"{m.name} {cfg.batch * cfg.frames / m.times[-1]:.2f}"
                                                                 for m in modes) + " fps")
        bar.close()
    report = {name: {**_summary(m, cfg), "gflops_per_frame": gflops[name]}
              for name, m in ((m.name, m) for m in modes)}
    return {"config": {k: v for k, v in cfg.__dict__.items()}, "modes": report, "ratios": _ratios(report),
            "skipped": list(skipped), "device": _device_name(cfg.device), "torch": torch.__version__,
            "threads": torch.get_num_threads(), "cpu_count": os.cpu_count()}


def _device_name(device: str) -> str:
    if device.startswith("cuda"):
        return torch.cuda.get_device_name(device)
    try:
        with open("/proc/cpuinfo") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        return f"cpu: {names[0]}" if names else "cpu"
    except OSError:
        return "cpu"


def _ratios(modes: dict[str, dict]) -> dict[str, float]:
    """Throughput ratios the targets are stated in."""
    pairs = {"streaming/naive_sliding": ("streaming", "naive_sliding"),
             "streaming_causal_cached/non_overlapping": ("streaming_causal_cached", "non_overlapping"),
             "streaming_causal/non_overlapping": ("streaming_causal", "non_overlapping"),
             "streaming_causal/naive_sliding": ("streaming_causal", "naive_sliding"),
             "streaming/naive_sliding_kernels": ("streaming", "naive_sliding_kernels"),
             "streaming_causal_cached/non_overlapping_kernels": ("streaming_causal_cached", "non_overlapping_kernels"),
             "streaming_causal/non_overlapping_kernels": ("streaming_causal", "non_overlapping_kernels"),
             "onnxruntime/streaming": ("onnxruntime", "streaming"),
             "openvino/streaming": ("openvino", "streaming"),
             "streaming/streaming_uncached": ("streaming", "streaming_uncached"),
             "streaming_causal_cached/streaming_causal": ("streaming_causal_cached", "streaming_causal")}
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
    from ..stream.engine import stream_frames
    from ..stream.sources import ArraySource
    from ..stream.tracker import ByteTracker
    from ..stream.writers import JsonlWriter

    model = bench_model(cfg, cfg.num_frames)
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
