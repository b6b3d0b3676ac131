"""Speed on the device: the paper's table through `transvisdrone.bench.runner`, the goals, and torch.compile.

Each case is one `run_benchmark` (modes round-robin, warm-up excluded, the median of the repeats),
fp16, with cuDNN's autotuner on. A case that raises (out of memory at 1280 px x 8, say) is recorded
as an error and the next one runs. `check_compile` times the exact streaming engine with its
backbone + neck and head compiled against the same engine in eager mode, in one loop.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch

from transvisdrone.bench.modes import bench_model, synthetic_frames
from transvisdrone.bench.runner import BenchConfig, run_benchmark
from transvisdrone.models import TransVisDrone
from transvisdrone.stream.engine import StreamingDetector, TorchStreamBackend

from .compare import compare_detections
from .plan import Plan, SpeedCase
from .runner import Budget, Check, Recorder

#: The issue's goals for an H100: (what, (scale, img, batch, mode), measure, comparison, target).
GOALS = (("l T=5 fp16 exact streaming, 640 px, batch 1: ms per frame", ("l", 640, 1, "streaming"), "latency_ms",
          "<=", 10.0),
         ("l T=5 fp16 exact streaming, 640 px, 8 streams: frames/s", ("l", 640, 8, "streaming"), "fps", ">=", 250.0),
         ("l T=5 fp16 exact streaming, 1280 px, 8 streams: frames/s", ("l", 1280, 8, "streaming"), "fps", ">=",
          75.0))
#: The paper's frame rates for `l`, T = 5, on an RTX A6000, by input side.
PAPER_FPS = {640: 87.7, 1280: 24.6}


@contextmanager
def cudnn_autotuner() -> Iterator[None]:
    saved = torch.backends.cudnn.benchmark
    torch.backends.cudnn.benchmark = True
    try:
        yield
    finally:
        torch.backends.cudnn.benchmark = saved


def bench_config(case: SpeedCase, plan: Plan, device: str) -> BenchConfig:
    """The case as a fp16 `BenchConfig`; batched streams take `plan.repeat_frames` frames per repeat in
    all (rounded up to T steps), so that every repeat takes about as long."""
    size = case.size
    steps = max(size.num_frames, plan.repeat_frames // case.batch)
    return BenchConfig(scale=size.scale, num_frames=size.num_frames, img_size=size.img_size, batch=case.batch,
                       device=device, half=True, repeats=plan.repeats, frames=steps, warmup=plan.warmup,
                       modes=case.modes, width_multiple=size.width_multiple)


def check_speed(plan: Plan, device: str, recorder: Recorder, budget: Budget) -> None:
    """One `measured` check per case that fits the budget (skipped ones say why)."""
    for case in plan.speed:
        if budget.left() < case.need_s:
            recorder.add(Check("speed", case.name, "skipped", reason=f"needs about {case.need_s:.0f} s, "
                                                                       f"{max(budget.left(), 0):.0f} s left"))
            continue
        start = time.perf_counter()
        try:
            with cudnn_autotuner():
                report = run_benchmark(bench_config(case, plan, device), log=lambda line: None)
        except Exception as err:  # the next case still runs; the report says what broke
            recorder.add(Check("speed", case.name, "error", reason=f"{type(err).__name__}: {str(err)[:500]}"))
            if device.startswith("cuda"):
                torch.cuda.empty_cache()
            continue
        modes = {name: {k: m[k] for k in ("fps", "latency_ms", "split_ms_per_frame", "gflops_per_frame")}
                 for name, m in report["modes"].items()}
        recorder.add(Check("speed", case.name, "measured",
                           {"scale": case.size.scale, "num_frames": case.size.num_frames,
                            "img_size": case.size.img_size, "batch": case.batch, "dtype": "fp16", "modes": modes,
                            "ratios": report["ratios"], "skipped_modes": report["skipped"]},
                           seconds=round(time.perf_counter() - start, 2)))


def goals(checks: list[Check]) -> list[dict[str, object]]:
    """Each goal with its measured value and `met`, `missed` or `not measured`."""
    measured = {(c.numbers["scale"], c.numbers["img_size"], c.numbers["batch"]): c.numbers["modes"]
                for c in checks if c.section == "speed" and c.status == "measured"}
    out = []
    for what, (scale, img, batch, mode), key, op, target in GOALS:
        value = measured.get((scale, img, batch), {}).get(mode, {}).get(key)
        status = "not measured" if value is None else \
            "met" if (value <= target if op == "<=" else value >= target) else "missed"
        out.append({"goal": what, "target": f"{op} {target:g}", "measured": value, "status": status})
    return out


class CompiledBackend(TorchStreamBackend):
    """The PyTorch streaming backend with backbone + neck and head run through `torch.compile`."""

    def __init__(self, model: TransVisDrone, backend: str, mode: str | None) -> None:
        super().__init__(model)
        self._extract = torch.compile(model.extract, backend=backend, mode=mode)
        self._head = torch.compile(model.head, backend=backend, mode=mode)

    def extract(self, frames: torch.Tensor) -> list[torch.Tensor]:
        return self._extract(frames)

    def head(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        return self._head(feats)


def _frames_per_s(engine: StreamingDetector, frames: list[np.ndarray], count: int) -> float:
    start = time.perf_counter()
    for i in range(count):
        engine(frames[i % len(frames)])  # detections come back to the host: the device is synchronised
    return count / (time.perf_counter() - start)


def check_compile(plan: Plan, device: str, recorder: Recorder) -> None:
    """Compile time, frames/s of the compiled and eager engines (batch 1, fp16 on a GPU), and how far
    the compiled engine's detections are from the eager one's."""
    size, cuda = plan.compile_size, device.startswith("cuda")
    cfg = BenchConfig(scale=size.scale, num_frames=size.num_frames, img_size=size.img_size, device=device,
                      half=cuda, width_multiple=size.width_multiple)
    model = bench_model(cfg, size.num_frames)
    frames = synthetic_frames(2 * size.num_frames, size.img_size, seed=2)
    kw = {"img_size": size.img_size, "square": True, "conf": 0.001, "max_detections": 100}
    eager = StreamingDetector.from_model(model, **kw)
    compiled = StreamingDetector(CompiledBackend(model, plan.compile_backend, plan.compile_mode), **kw)
    start = time.perf_counter()
    with cudnn_autotuner():
        got = compiled.predict(frames)  # compiles, and CUDA graphs record, on the first calls
        compile_s = time.perf_counter() - start
        want = eager.predict(frames)
        count = plan.repeat_frames
        rates = {"eager": [], "compiled": []}
        for _ in range(plan.repeats):
            rates["eager"].append(_frames_per_s(eager, frames, count))
            rates["compiled"].append(_frames_per_s(compiled, frames, count))
    fps = {k: round(statistics.median(v), 3) for k, v in rates.items()}
    agree = compare_detections(want, got, 0.001, 2e-2, size.img_size)
    recorder.add(Check("compile", f"{size.scale} T={size.num_frames} {size.img_size}px x1", "measured",
                       {"backend": plan.compile_backend, "mode": plan.compile_mode, "dtype": "fp16" if cuda else "fp32",
                        "compile_s": round(compile_s, 2), "fps": fps,
                        "speedup": round(fps["compiled"] / fps["eager"], 3), "agreement_with_eager": agree},
                       seconds=round(time.perf_counter() - start, 2)))
