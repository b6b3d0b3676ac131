"""Streaming frames/s on the CPU of the three engines `detect` runs: PyTorch eager (`--backend torch`),
onnxruntime and OpenVINO (`--backend onnxruntime` / `openvino`, both on the same ONNX export), at 1 and 2
threads, measured side by side in one run.

Models, on the frames of a real 640x512 visible clip (decoded once, before any timing):

- `shipped-320`: the shipped weights (n, T = 5) at their 320 px, as `transvisdrone export --frame-size 640x512`
  writes them (input 320x256);
- `n-640`: a freshly initialised n, T = 5 model (written with `Detector.save` and read back) at 640 px (input
  640x512): its speed is that of trained weights, its detections mean nothing.

Each engine streams as `detect` runs it (`StreamingDetector`, one frame at a time, conf 0.25, the detector
alone: a verifier runs in PyTorch whatever the backend, at the same cost). The PyTorch engine is clip-exact
with its first-layer q/k/v cache; the exported temporal part recomputes them from the feature ring. A cell is
`--warmup` untimed frames (after a reset) then `--frames` timed ones; cells are interleaved over `--rounds`
rounds, and the best round is reported (other work on a shared machine only ever slows a cell down), with
every round's value kept in the JSON. Ratios divide an engine's frames/s by PyTorch eager's at the same model
and thread count, from the same run. PyTorch's thread count is set with `torch.set_num_threads`, onnxruntime's
and OpenVINO's when their sessions are made (as `detect` does from PyTorch's count).

Usage: OMP_NUM_THREADS=1 python benchmarks/cpu_engines.py [--frames 30] [--warmup 5] [--rounds 2]
    [--models shipped-320 n-640]   (16 minutes on this 2-core machine beside other work, n-640 the most of it)
Writes benchmarks/cpu_engines.json and benchmarks/cpu_engines.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from transvisdrone.threads import prefer_passive_wait, usable_cores

prefer_passive_wait()  # as the command line does, before PyTorch starts

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from transvisdrone.api import Detector  # noqa: E402
from transvisdrone.config import ModelConfig  # noqa: E402
from transvisdrone.export.onnx import export_onnx  # noqa: E402
from transvisdrone.export.onnx_backend import OnnxStreamBackend  # noqa: E402
from transvisdrone.export.openvino_backend import OpenVinoStreamBackend  # noqa: E402
from transvisdrone.models import TransVisDrone  # noqa: E402
from transvisdrone.stream.engine import StreamingDetector  # noqa: E402
from transvisdrone.weights.format import inference_setup, model_from_weights, weights_or_shipped  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
VIDEO = ROOT.parent / "shared/data/svanstrom/visible/V_DRONE_001.mp4"
ENGINES = ("torch", "onnxruntime", "openvino")
THREADS = (1, 2)
CONF = 0.25


def cpu_name() -> str:
    """The CPU's model name (Linux), else `cpu`."""
    try:
        with open("/proc/cpuinfo") as f:
            return next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "cpu")
    except OSError:
        return "cpu"


def read_frames(video: Path, count: int) -> list[np.ndarray]:
    """The first `count` BGR frames of `video` (fewer if it is shorter)."""
    if not video.is_file():
        sys.exit(f"{video}: the benchmark clip is missing (the shared data is read in place, never copied)")
    cap = cv2.VideoCapture(str(video))
    frames = []
    while len(frames) < count:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames


def load_model(name: str, workdir: Path) -> tuple[TransVisDrone, int]:
    """(the model, its input's longer side) of `name`: `shipped-320` or `n-640`."""
    if name == "shipped-320":
        weights = weights_or_shipped(None)
        return model_from_weights(weights), inference_setup(weights).input_size()
    weights = workdir / "n-t5.safetensors"
    Detector.from_config(ModelConfig.preset("n", num_frames=5)).save(weights)
    return model_from_weights(weights), 640


def make_engines(model: TransVisDrone, img_size: int, frame_shape: tuple[int, int],
                 workdir: Path) -> dict[tuple[str, int], StreamingDetector]:
    """{(engine, threads): a single-stream engine}; both export backends run one export for `frame_shape` frames."""
    manifest = export_onnx(model, workdir, name="model", img_size=img_size, frame_size=frame_shape)
    engines = {}
    for threads in THREADS:
        engines["torch", threads] = StreamingDetector.from_model(model.eval(), img_size=img_size, conf=CONF)
        engines["onnxruntime", threads] = StreamingDetector(OnnxStreamBackend(manifest, threads=threads), conf=CONF)
        engines["openvino", threads] = StreamingDetector(OpenVinoStreamBackend(manifest, threads=threads), conf=CONF)
    return engines


def time_cell(step: Callable[[np.ndarray], object], frames: list[np.ndarray], warmup: int) -> dict[str, float]:
    """Frames/s and CPU ms per frame of `step` over `frames[warmup:]` after `frames[:warmup]` untimed."""
    for frame in frames[:warmup]:
        step(frame)
    timed = frames[warmup:]
    wall, cpu = time.perf_counter(), time.process_time()
    for frame in timed:
        step(frame)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"fps": len(timed) / wall, "cpu_ms_per_frame": 1000 * cpu / len(timed)}


@torch.inference_mode()
def measure(engines: dict[tuple[str, int], StreamingDetector], frames: list[np.ndarray], warmup: int,
            rounds: int) -> dict[str, dict]:
    """Per `engine/threads` cell: every round's frames/s and CPU ms per frame, the best round's, and the ratio
    of the best to PyTorch eager's best at the same thread count."""
    runs: dict[str, list[dict[str, float]]] = {f"{e}/{t}": [] for e, t in engines}
    for _ in range(rounds):
        for (engine_name, threads), engine in engines.items():
            torch.set_num_threads(threads)
            engine.reset()
            runs[f"{engine_name}/{threads}"].append(time_cell(engine, frames, warmup))
    cells = {}
    for key, values in runs.items():
        best = max(values, key=lambda v: v["fps"])
        cells[key] = {"fps": round(best["fps"], 2), "cpu_ms_per_frame": round(best["cpu_ms_per_frame"], 1),
                      "rounds_fps": [round(v["fps"], 2) for v in values]}
    for key, cell in cells.items():
        cell["vs_torch"] = round(cell["fps"] / cells[f"torch/{key.split('/')[1]}"]["fps"], 3)
    return cells


def markdown(report: dict) -> str:
    """The one-page table of `report`."""
    lines = ["# CPU engines: PyTorch eager, onnxruntime, OpenVINO", "",
             f"Command: `{report['command']}`; `{report['video']}` ({report['frames']} timed frames after "
             f"{report['warmup']} warm-up per cell, {report['rounds']} interleaved rounds, the best round shown); "
             f"{report['cpu']}, {report['usable_cores']} usable cores; torch {report['versions']['torch']}, "
             f"onnxruntime {report['versions']['onnxruntime']}, openvino {report['versions']['openvino']}; "
             f"{report['seconds']:.0f} s in all.", "",
             "Streaming one frame at a time as `detect` runs it (`StreamingDetector`, conf 0.25, no verifier). "
             "x torch: frames/s over PyTorch eager's at the same model and thread count, in this run.", "",
             "| model | input | threads | engine | frames/s | x torch | CPU ms/frame | frames/s per round |",
             "|---|---|---|---|---|---|---|---|"]
    for name, model in report["models"].items():
        for threads in THREADS:
            for engine in ENGINES:
                c = model["cells"][f"{engine}/{threads}"]
                lines.append(f"| {name} | {model['input']} | {threads} | {engine} | {c['fps']:.1f} | "
                             f"{c['vs_torch']:.2f} | {c['cpu_ms_per_frame']:.0f} | "
                             f"{' / '.join(f'{v:.1f}' for v in c['rounds_fps'])} |")
    loads = "; ".join(f"{name} {m['load_average_1min'][0]:.1f} -> {m['load_average_1min'][1]:.1f}"
                      for name, m in report["models"].items())
    lines += ["", f"Load average (1 min) on the machine before -> after each model's cells: {loads}. Where other "
              "jobs load the machine, the rates are far below an idle machine's (`contention.md`: the shipped "
              "detector with its verifier streams a 320x256 thermal clip at about 21 frames/s on 1 thread, idle); "
              "read the ratios, measured side by side.",
              "",
              "This machine has 2 cores shared with other work: a 2-thread cell needs both cores free for the "
              "whole cell, so its numbers are noisy (compare the rounds) and understate what 2 idle cores give; "
              "the 1-thread cells are the steadier comparison. onnxruntime's threads spin while they wait "
              "(its default), PyTorch's sleep (`OMP_WAIT_POLICY=PASSIVE`, as the commands set it).", ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=30, help="timed frames per cell")
    parser.add_argument("--warmup", type=int, default=5, help="untimed frames per cell first")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds; the best is reported")
    parser.add_argument("--models", nargs="+", choices=("shipped-320", "n-640"), default=["shipped-320", "n-640"])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "cpu_engines")
    args = parser.parse_args()
    import onnxruntime
    import openvino

    start = time.perf_counter()
    frames = read_frames(VIDEO, args.warmup + args.frames)
    threads_env = f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} " if "OMP_NUM_THREADS" in os.environ else ""
    report = {"command": " ".join([f"{threads_env}python benchmarks/cpu_engines.py", *sys.argv[1:]]),
              "video": str(VIDEO.relative_to(ROOT.parent)), "frames": len(frames) - args.warmup,
              "warmup": args.warmup, "rounds": args.rounds, "cpu": cpu_name(),
              "usable_cores": usable_cores(),
              "versions": {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__,
                           "openvino": openvino.__version__.split("-")[0]},
              "models": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.models:
            workdir = Path(tmp) / name
            workdir.mkdir()
            load = os.getloadavg()[0]
            model, img_size = load_model(name, workdir)
            engines = make_engines(model, img_size, frames[0].shape[:2], workdir)
            h, w = engines["onnxruntime", 1].backend.input_size
            cells = measure(engines, frames, args.warmup, args.rounds)
            report["models"][name] = {"img_size": img_size, "input": f"{w}x{h}", "cells": cells,
                                      "load_average_1min": [round(load, 2), round(os.getloadavg()[0], 2)]}
            report["seconds"] = round(time.perf_counter() - start, 1)
            # written after every model, so that a stopped run keeps what it measured
            args.out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
            args.out.with_suffix(".md").write_text(markdown(report))


if __name__ == "__main__":
    main()
