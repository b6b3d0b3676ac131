"""`transvisdrone info`: a model's config, parameter count and GFLOPs per frame."""

from __future__ import annotations

import argparse
import json

from ..config import ModelConfig, TemporalConfig
from .options import img_size, positive_int


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="print a model's config, parameters and GFLOPs per frame")
    p.add_argument("--model", default="s", help="scale n, s, m, l or x (default s)")
    p.add_argument("--frames", type=positive_int, default=5, help="clip length T (default 5)")
    p.add_argument("--classes", type=positive_int, default=1, help="number of classes (default 1)")
    p.add_argument("--p2", action="store_true", help="add the stride-4 P2 detection level")
    p.add_argument("--causal", action="store_true", help="causal temporal attention")
    p.add_argument("--temporal-dim", type=positive_int, default=None, help="reduced width of the temporal blocks")
    p.add_argument("--weights", help="read the model from a weights file instead")
    p.add_argument("--img", type=img_size, default=640, help="input size for GFLOPs (default 640)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..models import build_model
    from ..models.info import count_parameters, gflops_per_frame
    from ..weights.format import model_from_weights

    if args.weights:
        model = model_from_weights(args.weights)
    else:
        temporal = TemporalConfig(causal=args.causal, temporal_dim=args.temporal_dim)
        model = build_model(ModelConfig.preset(args.model, num_frames=args.frames, num_classes=args.classes,
                                               p2=args.p2, temporal=temporal))
    cfg = model.cfg
    params = count_parameters(model)
    temporal_params = count_parameters(model.temporal) if model.temporal is not None else 0
    flops = gflops_per_frame(model, args.img)
    report = {"scale": cfg.scale, "num_frames": cfg.num_frames, "num_classes": cfg.num_classes,
              "parameters": params, "temporal_parameters": temporal_params, "img_size": args.img,
              "gflops_per_frame": round(flops["total"], 3),
              "gflops_per_frame_by_part": {k: round(v, 3) for k, v in flops.items() if k != "total"},
              "config": cfg.to_dict()}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"TransVisDrone-{cfg.scale}  T={cfg.num_frames}  classes={cfg.num_classes}  levels={cfg.num_levels}"
          f"{'  causal' if cfg.temporal.causal else ''}{'  anchor-free head' if cfg.head == 'anchor_free' else ''}")
    print(f"parameters: {params:,} (temporal blocks {temporal_params:,})")
    parts = ", ".join(f"{k} {v:.2f}" for k, v in report["gflops_per_frame_by_part"].items())
    print(f"GFLOPs per frame at {args.img}x{args.img}: {flops['total']:.2f} ({parts})")
    return 0
