"""`transvisdrone convert-yolov5`: official YOLOv5 checkpoint -> transvisdrone safetensors weights."""

from __future__ import annotations

import argparse

from .options import positive_int


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="convert an official YOLOv5 v6.0+/v7.0 .pt to safetensors weights")
    p.add_argument("checkpoint", help="YOLOv5 checkpoint, e.g. yolov5l.pt")
    p.add_argument("output", help="output .safetensors file")
    p.add_argument("--frames", type=positive_int, default=1,
                   help="clip length T of the written model (default 1: plain YOLOv5; T > 1 adds fresh "
                        "temporal blocks)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..models import build_model
    from ..weights.format import load_matching, save_weights
    from ..weights.yolov5 import convert_yolov5

    cfg, state = convert_yolov5(args.checkpoint, num_frames=args.frames)
    model = build_model(cfg)
    counts = load_matching(model, state, source=args.checkpoint)
    save_weights(model, args.output, metadata={"source": f"yolov5:{args.checkpoint}"})
    print(f"{args.checkpoint}: YOLOv5{cfg.scale} ({cfg.num_classes} classes) -> {args.output} "
          f"(T={cfg.num_frames}; {counts['loaded']} tensors loaded, {counts['skipped']} fresh)")
    return 0
