"""Correctness on the device: the clip model and the streaming engine against the CPU and against fp32.

The shipped weights (trained, n, T = 5) run on a synthetic drone video as (1) the CPU in fp32, the
reference; (2) the device in fp32 with TF32 off; (3) the device in fp16 and in bf16. Each run
gives the clip model's raw outputs on one clip, `Detector.predict` (the clip model on each frame's
causal clip) and `StreamingDetector.predict` (the engine) over the video. The fp16 ONNX export
then runs in the engine on onnxruntime (its CUDA provider on a GPU) against the PyTorch engine in
fp32. A fresh model of the scale users train (BatchNorm statistics calibrated on its frames)
repeats (1) and (2): a random network amplifies rounding too much for (3) to say anything about a
trained one (fp16 moves its outputs by several percent). On the CPU (`--smoke`) the device is the
CPU itself, so (2) repeats the reference and (3) runs on the CPU.
"""

from __future__ import annotations

import copy
import json
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from transvisdrone import Detector
from transvisdrone.bench.modes import synthetic_frames
from transvisdrone.config import ModelConfig
from transvisdrone.data.letterbox import letterbox_params
from transvisdrone.data.synthetic import SynthConfig, SyntheticVideo
from transvisdrone.inference.clip_runner import frame_to_tensor
from transvisdrone.inference.postprocess import Detections
from transvisdrone.models import TransVisDrone, build_model
from transvisdrone.stream.engine import StreamingDetector
from transvisdrone.weights.format import model_from_weights, shipped_weights

from .compare import compare_detections, detections_agree, raw_error
from .plan import ModelSize, Plan
from .runner import Check, Recorder, timed

DTYPES = {"fp32": torch.float32, "fp16": torch.float16, "bf16": torch.bfloat16}


@dataclass
class Outputs:
    """One run of the model: raw clip outputs (per level, CPU) and detections per frame."""

    raw: list[torch.Tensor]
    clip: list[Detections]
    stream: list[Detections]


def calibrated_model(size: ModelSize, frames: list[np.ndarray], seed: int = 0) -> TransVisDrone:
    """A fresh fp32 CPU model whose BatchNorm statistics are measured on `frames`, in eval mode.

    Fresh statistics (mean 0, variance 1) let activations shrink layer by layer (to ~1e-9 at the last
    level of `l`, which fp16 flushes to zero); measured ones give them a trained network's scale.
    """
    torch.manual_seed(seed)
    model = build_model(ModelConfig.preset(size.scale, num_frames=size.num_frames,
                                           width_multiple=size.width_multiple))
    for m in model.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            m.reset_running_stats()
            m.momentum = None  # a cumulative average over the calibration pass
    model.train()
    with torch.no_grad():
        model(clip_tensor(frames, size)[None])
    return model.eval()


def clip_tensor(frames: list[np.ndarray], size: ModelSize) -> torch.Tensor:
    """The last T frames letterboxed to the input: Tensor[T, 3, H, W], RGB in [0, 1]."""
    box = letterbox_params(frames[0].shape[:2], size.img_size, 32)
    return torch.stack([frame_to_tensor(f, box) for f in frames[-size.num_frames:]])


@contextmanager
def exact_fp32() -> Iterator[None]:
    """TF32 off for cuDNN convolutions and matrix products (cuDNN allows it by default)."""
    saved = (torch.backends.cudnn.allow_tf32, torch.backends.cuda.matmul.allow_tf32)
    torch.backends.cudnn.allow_tf32 = torch.backends.cuda.matmul.allow_tf32 = False
    try:
        yield
    finally:
        torch.backends.cudnn.allow_tf32, torch.backends.cuda.matmul.allow_tf32 = saved


def on_device(model: TransVisDrone, device: str, dtype: torch.dtype) -> TransVisDrone:
    """A copy of `model` on `device` in `dtype`."""
    return copy.deepcopy(model).to(device, dtype).eval()


@torch.inference_mode()
def run_model(model: TransVisDrone, frames: list[np.ndarray], size: ModelSize, conf: float) -> Outputs:
    """Raw outputs on the last clip, `Detector.predict` and `StreamingDetector.predict` over `frames`."""
    param = next(model.parameters())
    raw = model(clip_tensor(frames, size)[None].to(param.device, param.dtype))
    clip = Detector(model, param.device).predict(frames, img_size=size.img_size, conf=conf, max_detections=100)
    engine = StreamingDetector.from_model(model, img_size=size.img_size, conf=conf, max_detections=100)
    return Outputs([r.float().cpu() for r in raw], clip, engine.predict(frames))


def _compare(name: str, ref: Outputs, got: Outputs, tol: float, size: ModelSize, conf: float,
             seconds: float) -> list[Check]:
    """The clip-model check (raw outputs and detections) and the streaming check of one pair of runs,
    named `name % "clip"` and `name % "stream"`."""
    raw = raw_error(ref.raw, got.raw)
    clip = compare_detections(ref.clip, got.clip, conf, tol, size.img_size)
    stream = compare_detections(ref.stream, got.stream, conf, tol, size.img_size)
    clip_ok = raw["raw_error"] <= tol and detections_agree(clip, tol, size.img_size)
    return [Check("correctness", name % "clip", "pass" if clip_ok else "fail", {**raw, **clip}, tol,
                  seconds=seconds),
            Check("correctness", name % "stream", "pass" if detections_agree(stream, tol, size.img_size) else "fail",
                  stream, tol, seconds=seconds)]


def check_correctness(plan: Plan, device: str, tolerances: dict[str, float], recorder: Recorder) -> None:
    """Record the checks of the module docstring: all of them on the shipped (trained) weights, the
    device-vs-CPU and stream-vs-clip ones on a fresh model of `plan.fresh`'s scale as well."""
    frames = synthetic_video(plan.check_frames, plan.check.img_size)
    trained = model_from_weights(shipped_weights()).eval()
    _device_checks("shipped", trained, frames, plan.check, plan.conf, device, tolerances, recorder,
                   low_precision=True)
    fresh_frames = synthetic_frames(plan.fresh_frames, plan.fresh.img_size, seed=1)
    fresh = calibrated_model(plan.fresh, fresh_frames)
    _device_checks(f"fresh_{plan.fresh.scale}", fresh, fresh_frames, plan.fresh, plan.conf, device, tolerances,
                   recorder, low_precision=False)
    check_onnx_half(trained, frames, plan, device, tolerances["fp16"], recorder)


def synthetic_video(count: int, img_size: int) -> list[np.ndarray]:
    """`count` BGR frames of a synthetic drone video (`data.synthetic`), img_size x 0.8 img_size."""
    video = SyntheticVideo(SynthConfig(videos=1, frames=count, size=(img_size, img_size * 4 // 5), seed=3), 0)
    return [video.render(i)[0] for i in range(count)]


def _device_checks(label: str, model: TransVisDrone, frames: list[np.ndarray], size: ModelSize, conf: float,
                   device: str, tolerances: dict[str, float], recorder: Recorder, low_precision: bool) -> None:
    """Device fp32 against the CPU, streaming against the clip model on the device, and (with
    `low_precision`) fp16 and bf16 against fp32 on the device."""
    ref = run_model(model, frames, size, conf)
    with timed() as t, exact_fp32():
        full = run_model(on_device(model, device, torch.float32), frames, size, conf)
    for check in _compare(f"{label}_%s_fp32_vs_cpu", ref, full, tolerances["fp32"], size, conf, t["seconds"]):
        check.numbers["devices"] = f"{device} vs cpu"
        recorder.add(check)
    agree = compare_detections(full.clip, full.stream, conf, tolerances["fp32"], size.img_size)
    recorder.add(Check("correctness", f"{label}_stream_vs_clip_fp32",
                       "pass" if detections_agree(agree, tolerances["fp32"], size.img_size) else "fail",
                       {**agree, "device": device}, tolerances["fp32"]))
    for name in ("fp16", "bf16") if low_precision else ():
        with timed() as t:
            low = run_model(on_device(model, device, DTYPES[name]), frames, size, conf)
        for check in _compare(f"{label}_%s_{name}_vs_fp32", full, low, tolerances[name], size, conf, t["seconds"]):
            check.numbers["device"] = device
            recorder.add(check)


def check_onnx_half(model: TransVisDrone, frames: list[np.ndarray], plan: Plan, device: str, tol: float,
                    recorder: Recorder) -> None:
    """The fp16 ONNX export (`export_onnx` checks each graph on onnxruntime's CPU provider), then the
    engine on it with the device's provider against the PyTorch engine in fp32 on the device, both on
    square inputs (an export's input size is fixed). Skipped where onnxruntime lacks the device's
    provider (the export alone is the CPU suite's test)."""
    name = "shipped_onnx_fp16_stream_" + ("cuda" if device.startswith("cuda") else "cpu")
    try:
        import onnxruntime as ort

        from transvisdrone.export.onnx import TOLERANCE, ExportError, export_onnx
        from transvisdrone.export.onnx_backend import OnnxStreamBackend
    except ImportError as err:
        recorder.add(Check("correctness", name, "skipped", reason=f"onnx export unavailable: {err}"))
        return
    provider = "CUDAExecutionProvider" if device.startswith("cuda") else "CPUExecutionProvider"
    if provider not in ort.get_available_providers():
        recorder.add(Check("correctness", name, "skipped", reason=f"onnxruntime {ort.__version__} has no {provider} "
                                                                  f"({', '.join(ort.get_available_providers())})"))
        return
    size = plan.check
    with tempfile.TemporaryDirectory() as work:
        with timed() as t:
            try:
                manifest = export_onnx(model, work, img_size=size.img_size, half=True)
            except ExportError as err:
                recorder.add(Check("correctness", "shipped_onnx_fp16_export", "fail", reason=str(err)))
                return
        errors = json.loads(manifest.read_text())["max_abs_error"]
        recorder.add(Check("correctness", "shipped_onnx_fp16_export", "pass",
                           {f"{part}_max_abs_vs_fp32": err for part, err in errors.items()}, TOLERANCE["float16"],
                           reason="export_onnx checks each graph on onnxruntime's CPU provider", seconds=t["seconds"]))
        backend = OnnxStreamBackend(manifest, device)
        used = backend.frame.get_providers()[0]
        if used != provider:
            recorder.add(Check("correctness", name, "skipped",
                               reason=f"onnxruntime could not start {provider} and fell back to {used}"))
            return
        kw = {"img_size": size.img_size, "square": True, "conf": plan.conf, "max_detections": 100}
        with timed() as t:
            got = StreamingDetector(backend, **kw).predict(frames)
        with exact_fp32():
            reference = StreamingDetector.from_model(on_device(model, device, torch.float32), **kw).predict(frames)
        numbers = {**compare_detections(reference, got, plan.conf, tol, size.img_size), "provider": used}
        recorder.add(Check("correctness", name, "pass" if detections_agree(numbers, tol, size.img_size) else "fail",
                           numbers, tol, seconds=t["seconds"]))
