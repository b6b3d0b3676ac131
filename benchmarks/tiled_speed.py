"""Streaming frames/s of `detect`'s engine with the default tiling, by frame size and kind of camera.

Frames of a real thermal and a real visible clip, resized to each size, stream through the shipped
detector's engine (`Detector.stream_engine()`, every default: tiles at the weights' scale for the kind),
with its verifier and without it, in one run at one thread. Reported per (kind, size): the tiles per
frame (and the whole-frame pass), frames/s with and without the verifier, the verifier's share of the
time, and the cost of a frame against the smallest size's.

    OMP_NUM_THREADS=1 python benchmarks/tiled_speed.py --frames 20 --out benchmarks/tiled_speed.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from transvisdrone.api import Detector
from transvisdrone.data.readers import VideoFileReader

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "svanstrom"
CLIPS = {"grey": DATA / "ir" / "IR_DRONE_001.mp4", "colour": DATA / "visible" / "V_DRONE_001.mp4"}
SIZES = ((320, 256), (640, 512), (1280, 1024), (1920, 1080))


def clip_frames(path: Path, count: int) -> list[np.ndarray]:
    """The first `count` frames of a video (BGR uint8)."""
    reader = VideoFileReader(path)
    try:
        return [reader.frame(i) for i in range(count)]
    finally:
        reader.release()


def time_engine(detector: Detector, frames: list[np.ndarray], warmup: int) -> tuple[float, str | None]:
    """(frames/s after `warmup` frames, the engine's tiling summary) of one fresh engine over `frames`."""
    engine, _ = detector.stream_engine(conf=0.25)
    for frame in frames[:warmup]:
        engine(frame)
    start = time.perf_counter()
    for frame in frames[warmup:]:
        engine(frame)
    return (len(frames) - warmup) / (time.perf_counter() - start), engine.tiling


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=20, help="timed frames per run (default 20)")
    parser.add_argument("--warmup", type=int, default=5, help="frames before timing (default 5)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "tiled_speed.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    with_verifier, alone = Detector.shipped(), Detector.shipped()
    alone.verifier = None
    rows = []
    for kind, clip in CLIPS.items():
        if not clip.exists():
            sys.exit(f"real data not found: {clip}")
        source = clip_frames(clip, args.frames + args.warmup)
        for width, height in SIZES:
            frames = [cv2.resize(f, (width, height), interpolation=cv2.INTER_LINEAR) for f in source]
            fps, tiling = time_engine(with_verifier, frames, args.warmup)
            fps_alone, _ = time_engine(alone, frames, args.warmup)
            rows.append({"kind": kind, "size": f"{width}x{height}", "tiling": tiling or "no tiling",
                         "fps": fps, "fps_without_verifier": fps_alone,
                         "verifier_share": 1 - fps / fps_alone})
            print(json.dumps(rows[-1]), flush=True)
    for row in rows:
        base = next(r for r in rows if r["kind"] == row["kind"])
        row["cost_vs_smallest"] = base["fps"] / row["fps"]
    result = {"threads": 1, "timed_frames": args.frames, "warmup": args.warmup,
              "weights": "shipped", "torch": torch.__version__, "rows": rows}
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
