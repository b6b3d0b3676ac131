"""`transvisdrone demo`: run the detector on a generated aerial clip and report what it did."""

from __future__ import annotations

import argparse
import time


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="detect on a generated clip with a freshly built model")
    p.add_argument("--model", default="n", help="scale (default n)")
    p.add_argument("--frames", type=int, default=5, help="clip length T (default 5)")
    p.add_argument("--img", type=int, default=320, help="input size (default 320)")
    p.add_argument("--length", type=int, default=12, help="frames in the generated clip (default 12)")
    p.set_defaults(func=run)


def moving_dot_clip(length: int, height: int = 256, width: int = 320):
    """A sky-blue gradient with a dark 6 px 'drone' moving diagonally; BGR uint8 frames."""
    import numpy as np

    sky = np.linspace(200, 140, height, dtype=np.float32)[:, None, None] * np.array([1.0, 0.85, 0.6])
    frames = []
    for i in range(length):
        frame = np.broadcast_to(sky, (height, width, 3)).astype(np.uint8).copy()
        x, y = 40 + 15 * i, 60 + 8 * i
        frame[y:y + 6, x:x + 6] = 40
        frames.append(frame)
    return frames


def run(args: argparse.Namespace) -> int:
    import torch

    from ..api import Detector
    from ..config import ModelConfig
    from ..model_info import count_parameters

    torch.manual_seed(0)
    detector = Detector.from_config(ModelConfig.preset(args.model, num_frames=args.frames))
    frames = moving_dot_clip(args.length)
    start = time.perf_counter()
    results = detector.predict(frames, img_size=args.img, conf=0.25)
    elapsed = time.perf_counter() - start
    print(f"built TransVisDrone-{args.model} with T={args.frames} ({count_parameters(detector.model):,} "
          f"parameters, untrained: no weights given)")
    print(f"ran streaming-style inference on a generated {len(frames)}-frame {frames[0].shape[1]}x"
          f"{frames[0].shape[0]} clip at {args.img} px: {len(frames) / elapsed:.1f} frames/s on "
          f"{detector.device}")
    print(f"detections per frame at conf 0.25: {[len(r) for r in results]}")
    return 0
