"""Throughput on a shared machine: the shipped detector with its verifier on a real 320x256
thermal video, streamed as `detect` runs it and in batches as `val` runs it, idle and beside a
competing CPU load, under several thread policies: every usable core with OpenMP's default
(spinning) wait, every core with `OMP_WAIT_POLICY=PASSIVE`, one thread, and `default`, what the
command line runs (`transvisdrone.threads`: its thread count with the passive wait).

Each cell runs in a fresh process (thread settings and `OMP_WAIT_POLICY` are read once, when
PyTorch's OpenMP runtime starts) and times at most `--frames` frames for at most `--cap` seconds
after `--warmup` untimed frames. The competing loads are separate processes, started before a
round of cells and stopped after it:

- `one-core`: one pure-Python busy loop (one of the cores taken);
- `torch-job`: another PyTorch process running 256x256 matmuls at its default thread count
  (every core), as a training run or a second detector would.

Cells are interleaved over `--repeats` rounds; the best and the median frames/s are reported,
with the loaded / idle ratio of each policy (1.0 = unaffected; 0.5 = half the frame rate) and the
cores that other work on the machine kept busy meanwhile.

Usage: python benchmarks/contention.py [--frames 150] [--cap 6] [--repeats 3] (about 20 minutes on 2 cores;
--repeats 1 takes about 7)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from transvisdrone.threads import usable_cores

if TYPE_CHECKING:
    from transvisdrone import Detector

ROOT = Path(__file__).resolve().parents[1]
VIDEO = ROOT.parent / "shared/data/svanstrom/ir/IR_DRONE_001.mp4"

CORES = usable_cores()

#: policy name -> (threads for torch.set_num_threads, or None for the command line's default:
#: `transvisdrone.threads`' count and wait policy; extra environment)
POLICIES: dict[str, tuple[int | None, dict[str, str]]] = {
    "all cores": (CORES, {}),
    "all cores, passive wait": (CORES, {"OMP_WAIT_POLICY": "PASSIVE"}),
    "1 thread": (1, {}),
    "default": (None, {}),
}

#: workload name -> what it times
WORKLOADS: dict[str, str] = {
    "stream": "`Detector.stream` frame by frame, as `detect` and `demo --source` run",
    "batch": "`Detector.predict` over decoded frames, 8 per backbone batch, as `val` runs",
}

#: load name -> the competing processes' code
LOADS: dict[str, list[str]] = {
    "idle": [],
    "one-core": ["while True: pass"],
    "torch-job": ["import torch\na = torch.randn(256, 256)\nwhile True: a @ a"],
}


def worker(video: str, workload: str, threads: int | None, frames: int, warmup: int,
           cap: float) -> dict[str, float]:
    """Run `workload` on `video` in this process; returns frames/s and CPU seconds per frame of the
    timed part. `stream`: `Detector.stream`, frame by frame as `detect` does; `batch`:
    `Detector.predict` over decoded frames, 8 per backbone batch, as `val` does."""
    from transvisdrone.threads import apply_threads, prefer_passive_wait

    if threads is None:
        prefer_passive_wait()  # as the command line does, before PyTorch starts
    import torch

    from transvisdrone import Detector

    apply_threads(threads, workload)
    detector = Detector.from_weights()
    if workload == "stream":
        count, seconds, cpu = _time_stream(detector, video, frames, warmup, cap)
    else:
        count, seconds, cpu = _time_batch(detector, video, frames, warmup, cap)
    return {"fps": count / seconds, "frames": count, "seconds": seconds, "cpu_s_per_frame": cpu / max(count, 1),
            "threads": torch.get_num_threads(), "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "")}


def _time_stream(detector: Detector, video: str, frames: int, warmup: int, cap: float) -> tuple[int, float, float]:
    """(frames, wall seconds, CPU seconds) streaming after `warmup` untimed frames, for at most `cap` s."""
    count, start, cpu = 0, 0.0, 0.0
    for i, _ in enumerate(detector.stream(video, img_size=320, conf=0.25)):
        if i == warmup:
            start, cpu = time.perf_counter(), time.process_time()
        elif i > warmup:
            count += 1
            if count >= frames or time.perf_counter() - start >= cap:
                break
    return count, time.perf_counter() - start, time.process_time() - cpu


def _time_batch(detector: Detector, video: str, frames: int, warmup: int, cap: float) -> tuple[int, float, float]:
    """(frames, wall seconds, CPU seconds) of `predict` over chunks of 16 decoded frames after an
    untimed chunk, until `frames` frames or `cap` seconds."""
    import cv2

    capture, decoded = cv2.VideoCapture(video), []
    while len(decoded) < frames + warmup and (item := capture.read())[0]:
        decoded.append(item[1])
    capture.release()
    detector.predict(decoded[:warmup], img_size=320, conf=0.001, iou=0.6)
    count, start, cpu = 0, time.perf_counter(), time.process_time()
    for first in range(warmup, len(decoded), 16):
        count += len(detector.predict(decoded[first:first + 16], img_size=320, conf=0.001, iou=0.6))
        if time.perf_counter() - start >= cap:
            break
    return count, time.perf_counter() - start, time.process_time() - cpu


def busy_seconds(pids: list[int] | None = None) -> float:
    """CPU seconds spent so far: by the whole machine (None, from /proc/stat) or by processes `pids`."""
    tick = os.sysconf("SC_CLK_TCK")
    if pids is None:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
        return (sum(fields[:8]) - fields[3] - fields[4]) / tick  # all but idle and iowait
    stats = [Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split() for pid in pids]
    return sum(int(s[11]) + int(s[12]) for s in stats) / tick  # utime + stime


def run_cell(args: argparse.Namespace, workload: str, policy: str, load_pids: list[int]) -> dict[str, float]:
    """One worker process under `policy`; adds `background_cores`: the mean number of cores that
    other work on the machine (neither the worker nor the competing load) kept busy meanwhile."""
    threads, extra = POLICIES[policy]
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OMP_WAIT_POLICY")}
    env.update(extra, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")]))
    cmd = [sys.executable, __file__, "--worker", workload, "--video", str(args.video), "--frames",
           str(args.frames), "--warmup", str(args.warmup), "--cap", str(args.cap)]
    cmd += ["--threads", str(threads)] if threads is not None else []
    before = _counters(load_pids)
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    wall, machine, load, own = (end - start for end, start in zip(_counters(load_pids), before, strict=True))
    return {**json.loads(out.stdout.strip().splitlines()[-1]), "background_cores": (machine - load - own) / wall}


def _counters(load_pids: list[int]) -> tuple[float, float, float, float]:
    """(wall clock, machine CPU s, competing load's CPU s, finished children's CPU s)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter(), busy_seconds(), busy_seconds(load_pids), usage.ru_utime + usage.ru_stime


def wait_for_quiet(max_cores: float, timeout: float) -> float:
    """Wait (at most `timeout` s) until the machine's other work keeps under `max_cores` cores busy
    over 2 s; returns the last reading."""
    deadline = time.time() + timeout
    while True:
        busy, start = busy_seconds(), time.perf_counter()
        time.sleep(2.0)
        cores = (busy_seconds() - busy) / (time.perf_counter() - start)
        if cores < max_cores or time.time() > deadline:
            return cores


def run_round(args: argparse.Namespace, load: str) -> dict[tuple[str, str], dict[str, float]]:
    """Every (workload, policy) cell once, beside `load`'s processes."""
    procs = [subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": ""})
             for code in LOADS[load]]
    try:
        time.sleep(2.0 if procs else 0.0)  # let the load start (torch import) before timing
        pids = [p.pid for p in procs]
        return {(w, p): run_cell(args, w, p, pids) for w in args.workloads for p in args.policies}
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait()


Results = dict[str, dict[str, dict[str, list[dict[str, float]]]]]  # workload -> load -> policy -> cells


def table(results: Results, workload: str, policies: list[str], loads: list[str]) -> list[str]:
    """Markdown rows for `workload`: frames/s per cell (best of the rounds, median in brackets),
    loaded / best-idle ratios of the best, and median CPU time per frame."""
    cells = results[workload]
    fps = {(p, ld): [r["fps"] for r in cells[ld][p]] for p in policies for ld in loads}
    cpu = {(p, ld): statistics.median(r["cpu_s_per_frame"] for r in cells[ld][p]) for p in policies for ld in loads}
    loaded = [ld for ld in loads if ld != "idle"]
    head = ["policy", "threads"] + [f"{ld} frames/s" for ld in loads] + [f"{ld} / idle" for ld in loaded]
    head += [f"{ld} CPU ms/frame" for ld in loads]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in policies:
        row = [p, str(cells[loads[0]][p][0]["threads"])]
        row += [f"{max(fps[p, ld]):.1f} ({statistics.median(fps[p, ld]):.1f})" for ld in loads]
        row += [f"{max(fps[p, ld]) / max(fps[p, 'idle']):.2f}" for ld in loaded]
        rows.append("| " + " | ".join(row + [f"{1e3 * cpu[p, ld]:.0f}" for ld in loads]) + " |")
    background = {ld: [r["background_cores"] for p in policies for r in cells[ld][p]] for ld in loads}
    rows += ["", "Other work on the machine during the cells (cores it kept busy, min / median / max): " + "; ".join(
        f"{ld} {min(v):.2f} / {statistics.median(v):.2f} / {max(v):.2f}" for ld, v in background.items()) + "."]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--video", type=Path, default=VIDEO, help="a 320x256 thermal video")
    parser.add_argument("--frames", type=int, default=150, help="timed frames per cell, at most")
    parser.add_argument("--warmup", type=int, default=10, help="untimed frames first")
    parser.add_argument("--cap", type=float, default=6.0, help="timed seconds per cell, at most")
    parser.add_argument("--repeats", type=int, default=3, help="rounds of every cell")
    parser.add_argument("--workloads", nargs="+", choices=WORKLOADS, default=list(WORKLOADS))
    parser.add_argument("--policies", nargs="+", choices=list(POLICIES), default=list(POLICIES))
    parser.add_argument("--loads", nargs="+", choices=list(LOADS), default=list(LOADS))
    parser.add_argument("--quiet", type=float, default=0.5,
                        help="before each round, wait (up to 30 s) until other work keeps fewer cores busy")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/contention")
    parser.add_argument("--worker", choices=WORKLOADS, help=argparse.SUPPRESS)
    parser.add_argument("--threads", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(str(args.video), args.worker, args.threads, args.frames, args.warmup, args.cap)))
        return
    if not args.video.exists():
        raise SystemExit(f"{args.video} not found (the Svanstrom thermal videos, see ../shared/data/README.md)")
    loads = ["idle"] + [ld for ld in args.loads if ld != "idle"]
    results: Results = {w: {ld: {p: [] for p in args.policies} for ld in loads} for w in args.workloads}
    begin = time.time()
    for r in range(args.repeats):
        for load in loads:
            quiet = wait_for_quiet(args.quiet, 30.0)
            for (workload, policy), cell in run_round(args, load).items():
                results[workload][load][policy].append(cell)
                print(f"round {r + 1}/{args.repeats} (others {quiet:.2f} cores before) {load:>9} {workload:>6} | "
                      f"{policy:<24} {cell['fps']:6.2f} frames/s ({1e3 * cell['cpu_s_per_frame']:.0f} CPU "
                      f"ms/frame; background {cell['background_cores']:.2f} cores)", flush=True)
    write_report(args, results, loads, time.time() - begin)


def write_report(args: argparse.Namespace, results: Results, loads: list[str], seconds: float) -> None:
    """benchmarks/contention.json (every cell) and .md (the tables)."""
    video = args.video.resolve()
    video = video.relative_to(ROOT.parent) if video.is_relative_to(ROOT.parent) else video
    meta = {"video": str(video), "frames": args.frames, "warmup": args.warmup, "cap_s": args.cap,
            "repeats": args.repeats, "cpu_count": os.cpu_count(), "usable_cores": CORES,
            "minutes": round(seconds / 60, 1),
            "policies": {p: {"threads": t, "env": e} for p, (t, e) in POLICIES.items() if p in args.policies},
            "loads": {ld: LOADS[ld] for ld in loads}}
    args.out.with_suffix(".json").write_text(json.dumps({"meta": meta, "results": results}, indent=1) + "\n")
    lines = ["# Throughput beside a competing CPU load", "",
             f"Command: `python benchmarks/contention.py --frames {args.frames} --cap {args.cap:g} --repeats "
             f"{args.repeats}`; `{video}`, the shipped detector and verifier at 320 px, {CORES} usable cores, "
             f"{args.repeats} interleaved rounds ({meta['minutes']} minutes). Frames/s: the best round (the "
             "median in brackets), since other work on the machine only ever slows a cell down; the ratios "
             "divide best by best. `default` is what the command line runs: `transvisdrone.threads`' "
             "count with `OMP_WAIT_POLICY=PASSIVE`.", ""]
    for workload in args.workloads:
        lines += [f"## {workload}: {WORKLOADS[workload]}", ""] + table(results, workload, args.policies, loads) + [""]
    args.out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
