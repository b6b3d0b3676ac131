"""`transvisdrone benchmark`: throughput and latency of every way to run the detector, in one run."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..bench.config import MODES
from .options import device, img_size, non_negative_int, positive_int


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="frames per second and latency: YOLOv5 baseline, sliding clips, streaming, "
                                         "causal streaming, non-overlapping clips, onnxruntime, OpenVINO")
    p.add_argument("--weights",
                   help="weights file to time (.safetensors; default: the weights shipped with the package); the "
                        "yolov5 (T = 1) and causal modes time fresh models of its scale")
    p.add_argument("--model", help="time a freshly built model of this scale (n, s, m, l or x) instead of weights")
    p.add_argument("--frames", type=positive_int, help="with --model: clip length T (default 5)")
    p.add_argument("--img", type=img_size,
                   help="square input size (default: the size the weights were trained at; 640 with --model)")
    p.add_argument("--batch", type=positive_int, default=1, help="streams batched per forward (default 1)")
    p.add_argument("--device", type=device, default="cpu", help="cpu, cuda, cuda:N or mps (default cpu)")
    p.add_argument("--half", action="store_true", help="fp16 model (GPU)")
    p.add_argument("--temporal-dim", type=positive_int, default=None,
                   help="also time streaming with temporal blocks at this width")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="modes to time (default all)")
    p.add_argument("--repeats", type=positive_int, default=5,
                   help="timed repeats per mode; the median is reported (default 5)")
    p.add_argument("--repeat-frames", type=positive_int, default=10,
                   help="frames per repeat, rounded up to a multiple of T")
    p.add_argument("--warmup", type=non_negative_int, default=5, help="untimed frames per mode first (default 5)")
    p.add_argument("--threads", type=int, default=None,
                   help="CPU threads for PyTorch, onnxruntime and OpenVINO (default: PyTorch's); on a machine shared "
                        "with other "
                        "work 1 avoids threads stalling on each other")
    p.add_argument("--rss-frames", type=non_negative_int, default=0,
                   help="then stream this many synthetic frames (with tracking and a jsonl writer) and record RSS")
    p.add_argument("--json-out", default=None, help="write the report as JSON here")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _command(args: argparse.Namespace) -> str:
    """The command line that reproduces this run."""
    model = f"--model {args.model} --frames {args.frames}" if args.model else f"--weights {args.weights}"
    parts = [f"transvisdrone benchmark {model} --img {args.img} --batch "
             f"{args.batch} --device {args.device} --repeats {args.repeats} --repeat-frames {args.repeat_frames} "
             f"--warmup {args.warmup}"]
    parts += ["--half"] if args.half else []
    parts += [f"--threads {args.threads}"] if args.threads else []
    parts += [f"--temporal-dim {args.temporal_dim}"] if args.temporal_dim else []
    parts += ["--modes " + " ".join(args.modes)] if list(args.modes) != list(MODES) else []
    parts += [f"--rss-frames {args.rss_frames}"] if args.rss_frames else []
    parts += [f"--json-out {args.json_out}"] if args.json_out else []
    return " ".join(parts)


def _model_arguments(args: argparse.Namespace) -> None:
    """Fill in what is timed: `--model` (a fresh model, T and input from `--frames` / `--img`) or the weights
    (`--weights` or the shipped ones: their scale and T, their trained input size unless `--img`)."""
    from ..config import SCALES
    from ..errors import ConfigError
    from ..weights.format import inference_setup, model_config, weights_or_shipped

    if args.model is not None:
        if args.weights is not None:
            raise ConfigError("--model times a fresh model and --weights a file: give one")
        if args.model not in SCALES:
            raise ConfigError(f"--model must be one of {' '.join(SCALES)}, got {args.model!r}")
        args.frames, args.img, args.scale = args.frames or 5, args.img or 640, args.model
        return
    if args.frames is not None:
        raise ConfigError("--frames goes with --model; weights carry their own clip length")
    args.weights = str(weights_or_shipped(args.weights))
    model_cfg = model_config(args.weights)
    args.scale, args.frames = model_cfg.scale, model_cfg.num_frames
    args.img = args.img or inference_setup(args.weights).input_size() or 640


def run(args: argparse.Namespace) -> int:
    import torch

    from ..bench.runner import BenchConfig, format_table, rss_profile, run_benchmark

    if args.threads:
        torch.set_num_threads(args.threads)
    _model_arguments(args)
    cfg = BenchConfig(scale=args.scale, num_frames=args.frames, weights=args.weights, img_size=args.img,
                      batch=args.batch,
                      device=args.device, half=args.half, repeats=args.repeats, frames=args.repeat_frames,
                      warmup=args.warmup, temporal_dim=args.temporal_dim, modes=tuple(args.modes),
                      threads=args.threads)
    report = run_benchmark(cfg, log=lambda line: print(line, file=sys.stderr), progress=not args.no_progress)
    report["command"] = _command(args)
    print(format_table(report))
    if args.rss_frames:
        report["rss"] = rss_profile(cfg, args.rss_frames)
        rss = report["rss"]["rss_mb"]
        print(f"RSS over {args.rss_frames} streamed frames: {rss[0]:.1f} MB -> {rss[-1]:.1f} MB "
              f"(max {max(rss):.1f} MB)")
    if args.json_out:
        Path(args.json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json_out).write_text(json.dumps(report, indent=2) + "\n")
    return 0
