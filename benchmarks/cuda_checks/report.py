"""The GPU check's report: the machine it ran on, and the checks as JSON and as a markdown table."""

from __future__ import annotations

import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import torch

import transvisdrone

from .runner import VERIFYING, Check
from .speed import PAPER_FPS

GIB = 1024**3
SPLIT = ("backbone_neck", "temporal", "head", "nms")


def environment(device: str) -> dict[str, Any]:
    """Versions, CPU and (on CUDA) the card: name, memory, compute capability and driver."""
    env: dict[str, Any] = {"python": platform.python_version(), "torch": torch.__version__,
                           "cuda": torch.version.cuda, "cudnn": torch.backends.cudnn.version(),
                           "transvisdrone": getattr(transvisdrone, "__version__", None), "cpu": _cpu_name(),
                           "cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(), "device": device}
    if device.startswith("cuda"):
        props = torch.cuda.get_device_properties(device)
        env.update(gpu=props.name, gpu_memory_gib=round(props.total_memory / GIB, 1),
                   capability=f"{props.major}.{props.minor}", driver=_driver())
    try:
        import onnxruntime

        env.update(onnxruntime=onnxruntime.__version__, onnxruntime_providers=onnxruntime.get_available_providers())
    except ImportError as err:
        env["onnxruntime"] = f"not importable: {err}"
    return env


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")),
                        platform.processor())
    except OSError:
        return platform.processor()


def _driver() -> str | None:
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=driver_version", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=20)
        return out.stdout.strip() or None
    except (OSError, subprocess.TimeoutExpired):
        return None


def write_json(path: Path, report: dict[str, Any], checks: list[Check]) -> None:
    path.write_text(json.dumps({**report, "checks": [c.to_dict() for c in checks]}, indent=2, default=str) + "\n")


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, list) and len(value) > 6:
        return f"{_fmt(value[0])} … {_fmt(value[-1])} ({len(value)})"
    return str(value)


def _summary(check: Check) -> str:
    """The check's scalar numbers (and short lists) as `key value` pairs."""
    parts = [f"{k} {_fmt(v)}" for k, v in check.numbers.items() if v is not None and not isinstance(v, dict)]
    if check.reason and check.status != "pass":
        parts.append(check.reason.splitlines()[0][:300])
    return "; ".join(parts).replace("|", "/")


def _device_line(env: dict[str, Any]) -> str:
    if "gpu" in env:
        card = (f"{env['gpu']} ({env['gpu_memory_gib']} GiB, compute capability {env['capability']}, "
                f"driver {env.get('driver') or 'unknown'})")
    else:
        card = f"CPU only ({env['cpu']}, {env['torch_threads']} threads)"
    return (f"{card}; PyTorch {env['torch']} (CUDA {env['cuda']}, cuDNN {env['cudnn']}), "
            f"onnxruntime {env.get('onnxruntime')} ({', '.join(env.get('onnxruntime_providers', []))})")


def _setup_line(setup: dict[str, Any]) -> str:
    if setup.get("seconds") is None:
        return "not timed (gpu_check.py run directly)"
    return f"{setup['seconds']:.1f} s" + (f" ({setup['note']})" if setup.get("note") else "")


def _speed_rows(checks: list[Check]) -> list[str]:
    rows = ["| model | input | streams | mode | frames/s | latency ms | x YOLOv5 | ms/frame: backbone+neck / temporal "
            "/ head / nms |", "|---|---|---|---|---|---|---|---|"]
    for c in checks:
        if c.section != "speed" or c.status != "measured":
            continue
        n, modes = c.numbers, c.numbers["modes"]
        base = modes.get("yolov5", {}).get("fps")
        for name, m in modes.items():
            split = " / ".join(f"{m['split_ms_per_frame'][k]:.2f}" for k in SPLIT)
            ratio = f"{m['fps'] / base:.2f}" if base else "-"
            rows.append(f"| {n['scale']} T={n['num_frames']} | {n['img_size']} | {n['batch']} | {name} | "
                        f"{m['fps']:.1f} | {m['latency_ms']:.2f} | {ratio} | {split} |")
    return rows


def markdown(report: dict[str, Any], checks: list[Check]) -> str:
    """A page a user can read: the machine, every check with its numbers, the speed table and the goals."""
    env, failed = report["environment"], [c for c in checks if c.section in VERIFYING and c.status in ("fail", "error")]
    setup = report.get("setup") or {}
    verdict = (f"**{len(failed)} correctness check(s) failed:** {', '.join(c.name for c in failed)}" if failed
               else "All correctness checks that ran passed.")
    lines = [f"# GPU check{' (smoke sizes)' if report['smoke'] else ''}", "",
             f"Device: {_device_line(env)}.", "",
             f"Set-up: {_setup_line(setup)}; checks: "
             f"{report['elapsed_s']:.0f} s of a {report['budget_s']:.0f} s budget. Command: `{report['command']}`.",
             "", verdict, "", "## Checks", "", "| section | check | status | numbers | tolerance |",
             "|---|---|---|---|---|"]
    lines += [f"| {c.section} | {c.name} | {c.status} | {_summary(c)} | "
              f"{'' if c.tolerance is None else _fmt(c.tolerance)} |" for c in checks if c.section in VERIFYING]
    lines += ["", "## Speed", "", "fp16, batch = streams stepped together; frames/s over all streams; latency is the "
              "time from a frame's arrival to its detections (the median of the repeats after warm-up). The paper "
              "reports " + ", ".join(f"{v} frames/s at {k} px" for k, v in PAPER_FPS.items())
              + " for `l`, T = 5, on an RTX A6000.", ""]
    lines += _speed_rows(checks)
    lines += ["", "## Goals", "", "| goal | target | measured | status |", "|---|---|---|---|"]
    lines += [f"| {g['goal']} | {g['target']} | {'-' if g['measured'] is None else _fmt(g['measured'])} | "
              f"{g['status']} |" for g in report["goals"]]
    others = [c for c in checks if (c.section not in VERIFYING and c.status != "measured") or c.section == "compile"]
    if others:
        lines += ["", "## Compile, skipped and failed runs", ""]
        lines += [f"- {c.section} {c.name}: {c.status}; {_summary(c)}"
                  + (f"; fps {c.numbers['fps']}" if "fps" in c.numbers else "") for c in others]
    return "\n".join(lines) + "\n"
