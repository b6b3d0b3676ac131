"""Training throughput on this machine: clips/s, peak memory and the share of time waiting for data.

Each configuration trains one short epoch (`epoch_size` clips) on a synthetic dataset, in a fresh
process so that its peak resident memory is its own, and reads `seconds` and `data_wait` from the
run's results.csv.

Usage: python benchmarks/train_throughput.py [--out benchmarks/train_throughput.md]
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import subprocess
import sys
from pathlib import Path

CONFIGS = [("n", 320, 5, 4, 16), ("s", 640, 5, 2, 4)]  # scale, img, T, batch, clips per epoch


def run_one(data_yaml: str, out: str, scale: str, img: int, frames: int, batch: int, clips: int) -> dict:
    import torch

    from transvisdrone.engine.distributed import DistInfo
    from transvisdrone.engine.train_config import load_train_config
    from transvisdrone.engine.trainer import Trainer

    cfg = load_train_config(None, {"epochs": 1, "batch": batch, "workers": 2, "val_every": 1000,
                                   "model": {"scale": scale, "num_frames": frames},
                                   "data": {"img_size": img, "epoch_size": clips}})
    Trainer(cfg, data_yaml, out, DistInfo(0, 1, torch.device("cpu"))).run()
    row = next(csv.DictReader((Path(out) / "results.csv").open()))
    return {"scale": scale, "img": img, "T": frames, "batch": batch, "clips": clips,
            "clips_per_s": clips / float(row["seconds"]), "data_wait": float(row["data_wait"]),
            "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--work", default="runs/train_throughput")
    parser.add_argument("--out", default="benchmarks/train_throughput.md")
    args = parser.parse_args()
    from transvisdrone.data.synthetic import SynthConfig, write_synthetic

    data = write_synthetic(Path(args.work) / "data", SynthConfig(videos=4, frames=40, size=(640, 512), seed=1))
    rows = []
    for scale, img, frames, batch, clips in CONFIGS:
        code = (f"import sys, json; sys.path.insert(0, 'benchmarks'); import train_throughput as b; "
                f"print(json.dumps(b.run_one({str(data)!r}, {args.work + f'/{scale}{img}'!r}, {scale!r}, {img}, "
                f"{frames}, {batch}, {clips})))")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(rows[-1], flush=True)
    lines = ["# Training throughput on the CPU (2 cores)", "",
             "Command: `python benchmarks/train_throughput.py`; synthetic 640x512 video, 2 loader workers, fp32.", "",
             "| scale | img | T | batch | clips | clips/s | data wait share | peak RSS GiB |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['scale']} | {r['img']} | {r['T']} | {r['batch']} | {r['clips']} | {r['clips_per_s']:.3f} | "
              f"{r['data_wait']:.3f} | {r['peak_rss_gib']:.2f} |" for r in rows]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
