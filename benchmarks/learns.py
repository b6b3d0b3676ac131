"""Evidence that training learns, and what the temporal model adds: `n` with T = 3 against T = 1.

Both arms train on the same synthetic dataset (`transvisdrone synth --difficulty temporal`: drones
look like static specks, only motion separates them from clutter) for the same number of epochs,
from scratch, on the CPU, and are scored on the same validation split. Equal epochs, not equal
wall-clock: the T = 3 arm costs more per epoch (its time is reported).

Usage: python benchmarks/learns.py [--epochs 6] [--img 160] [--difficulty temporal|normal|easy]
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import torch

from transvisdrone.data.synthetic import SynthConfig, write_synthetic
from transvisdrone.engine.distributed import DistInfo
from transvisdrone.engine.train_config import load_train_config
from transvisdrone.engine.trainer import Trainer


def train_arm(data_yaml: Path, out: Path, frames: int, epochs: int, img: int) -> dict:
    cfg = load_train_config(None, {
        "epochs": epochs, "batch": 8, "workers": 2, "lr0": 0.002, "warmup_min_iters": 20, "nominal_batch": 8,
        "model": {"scale": "n", "num_frames": frames}, "data": {"img_size": img,
                                                                "eval_every": 2}})
    start = time.time()
    Trainer(cfg, data_yaml, out, DistInfo(0, 1, torch.device("cpu"))).run()
    rows = list(csv.DictReader((out / "results.csv").open()))
    best = max(rows, key=lambda r: float(r["val/ap50"] or 0))
    return {"T": frames, "epochs": epochs, "best_ap50": float(best["val/ap50"]), "best_epoch": int(best["epoch"]) + 1,
            "last_ap50": float(rows[-1]["val/ap50"]), "precision": float(best["val/precision"]),
            "recall": float(best["val/recall"]), "minutes": round((time.time() - start) / 60, 1)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--epochs", type=int, default=6)
    parser.add_argument("--img", type=int, default=160)
    parser.add_argument("--difficulty", default="temporal", choices=["easy", "normal", "temporal"])
    parser.add_argument("--work", default="runs/learns")
    parser.add_argument("--out", default=None, help="default benchmarks/learns-DIFFICULTY.md")
    args = parser.parse_args()
    work = Path(args.work) / args.difficulty
    data = write_synthetic(work / "data", SynthConfig(videos=8, frames=60, size=(320, 256), seed=3,
                                                      difficulty=args.difficulty))
    results = [train_arm(data, work / f"T{t}", t, args.epochs, args.img) for t in (1, 3)]
    lines = ["# Training learns; T = 3 against T = 1 on synthetic video", "",
             f"Command: `python benchmarks/learns.py --epochs {args.epochs} --img {args.img} --difficulty "
             f"{args.difficulty}` (CPU, 2 cores).",
             f"Data: `SynthConfig(videos=8, frames=60, size=(320, 256), seed=3, difficulty='{args.difficulty}')`, "
             "split by the generator; validation scores every 2nd frame, AP50 = VOC 11-point.", "",
             "| T | epochs | best val AP50 (epoch) | last AP50 | P | R | minutes |", "|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['T']} | {r['epochs']} | {r['best_ap50']:.3f} ({r['best_epoch']}) | {r['last_ap50']:.3f} | "
                     f"{r['precision']:.3f} | {r['recall']:.3f} | {r['minutes']} |")
    Path(args.out or f"benchmarks/learns-{args.difficulty}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
