"""Parameters and GFLOPs per frame for every preset and T, and CPU forward time per frame.

Usage: python benchmarks/model_table.py [--img 640] [--out benchmarks/model_table.json]
Forward time: median of 5 runs after 2 warm-up runs, one T-frame clip at batch 1, divided by T;
the single-frame (T = 1) model is measured in the same run as the baseline.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch

from transvisdrone.config import ModelConfig
from transvisdrone.models import build_model
from transvisdrone.models.info import count_parameters, gflops_per_frame


@torch.inference_mode()
def forward_ms_per_frame(model: torch.nn.Module, img: int, repeats: int = 5) -> float:
    clip = torch.rand(1, model.num_frames, 3, img, img)
    for _ in range(2):
        model(clip)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        model(clip)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000 / model.num_frames


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--img", type=int, default=640)
    parser.add_argument("--out", default="benchmarks/model_table.json")
    parser.add_argument("--timed-scales", default="ns")
    args = parser.parse_args()
    rows = []
    for scale in "nsmlx":
        for t in (1, 3, 5):
            model = build_model(ModelConfig.preset(scale, num_frames=t)).eval()
            row = {"scale": scale, "num_frames": t, "parameters": count_parameters(model),
                   "gflops_per_frame": gflops_per_frame(model, args.img)}
            if scale in args.timed_scales:
                row["cpu_forward_ms_per_frame"] = forward_ms_per_frame(model, args.img)
            rows.append(row)
            print(json.dumps(row), flush=True)
    meta = {"img_size": args.img, "torch": torch.__version__, "threads": torch.get_num_threads()}
    Path(args.out).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
