"""`val` in N processes of one thread (torchrun) against one process of N threads, on the same videos.

    python benchmarks/scale_out.py --videos 4 --every 8 --processes 2 --repeats 2

Runs `val` on the first `--videos` thermal drone videos of the data YAML's split (320x256: one input
each, no tiles), alternating `torchrun --nproc_per_node N` (one thread each) and one process at
`--threads N`, each in fresh processes, after one run that fills the frame cache both read. Compares
the command's wall time (start-up included) and the evaluation's own (`seconds` in metrics.json:
on rank 0, from the first video to the merged result), and checks that the metrics agree. Writes
`benchmarks/scale_out.json` and `.md`.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from val_speed import METRICS

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def subset_yaml(data: Path, split: str, count: int, out: Path) -> Path:
    """A data YAML of the first `count` IR drone videos of `split`, as split `test`."""
    spec = yaml.safe_load(data.read_text())
    chosen = [v for v in spec[split] if v.startswith("ir/IR_DRONE")][:count]
    root = (data.parent / spec["root"]).resolve()
    out.write_text(yaml.safe_dump({"format": spec["format"], "root": str(root), "names": spec["names"],
                                   "test": chosen}))
    return out


def run_val(data: Path, every: int, out: Path, cache: Path, processes: int, threads: int) -> dict:
    """metrics.json of one `val` run, with its wall time (`wall_seconds`) added."""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    launcher = [sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={processes}",
                f"--master_port={_free_port()}", "-m", "transvisdrone"] if processes > 1 else \
        [sys.executable, "-m", "transvisdrone"]
    command = [*launcher, "val", "--data", str(data), "--split", "test", "--every", str(every), "--out", str(out),
               "--cache-dir", str(cache), "--no-progress", "--threads", str(threads)]
    begin = time.perf_counter()
    subprocess.run(command, check=True, env=env, capture_output=True, text=True)
    report = json.loads((out / "metrics.json").read_text())
    return {**report, "wall_seconds": time.perf_counter() - begin}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT / "configs" / "svanstrom-3way-final.yaml")
    parser.add_argument("--split", default="val")
    parser.add_argument("--videos", type=int, default=4, help="thermal drone videos")
    parser.add_argument("--every", type=int, default=8)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "scale_out")
    args = parser.parse_args(argv)
    n = args.processes
    sides = {f"1 process x {n} threads": (1, n), f"{n} processes x 1 thread": (n, 1)}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data, cache = subset_yaml(args.data, args.split, args.videos, tmp / "data.yaml"), tmp / "cache"
        run_val(data, args.every, tmp / "warm", cache, 1, n)  # fills the frame cache both sides read
        runs: dict[str, list[dict]] = {side: [] for side in sides}
        for repeat in range(args.repeats):
            for side, (processes, threads) in sides.items():
                runs[side].append(run_val(data, args.every, tmp / f"{repeat}-{processes}", cache, processes, threads))
    wall = {side: [r["wall_seconds"] for r in rs] for side, rs in runs.items()}
    evaluation = {side: [r["seconds"] for r in rs] for side, rs in runs.items()}
    median = {side: {"wall": statistics.median(wall[side]), "evaluation": statistics.median(evaluation[side])}
              for side in sides}
    one, many = sides
    metrics = {side: {k: rs[0][k] for k in METRICS} for side, rs in runs.items()}
    report = {"data": str(args.data.resolve().relative_to(ROOT)), "split": args.split,
              "videos": runs[one][0]["videos"], "every": args.every,
              "cpus": os.cpu_count(), "wall_seconds": wall, "evaluation_seconds": evaluation, "median": median,
              "speedup_wall": round(median[one]["wall"] / median[many]["wall"], 3),
              "speedup_evaluation": round(median[one]["evaluation"] / median[many]["evaluation"], 3),
              "metrics": metrics, "metrics_equal": metrics[one] == metrics[many]}
    args.out.with_suffix(".json").write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
