"""One run that proves the CUDA paths and measures the paper's speed table (README, "GPU check").

Sections, in order of value, each skipped with its reason when the time budget has too little left:

1. correctness: the clip model and the streaming engine on the device against the CPU (fp32, TF32
   off) and fp16 / bf16 against fp32; the fp16 ONNX export on onnxruntime's CUDA provider.
2. training: AMP steps of the trainer (finite, falling loss, GradScaler on, clips/s, memory per clip).
3. distributed: `torchrun --nproc_per_node 1 -m transvisdrone train` over nccl with SyncBatchNorm.
4. speed: `transvisdrone.bench.runner` for `l`, T = 5 at 640 and 1280 px (batch 1 and 8 streams), `n` and
   `s` at 640, all fp16, then the goals; 5. compile: the engine under torch.compile with CUDA graphs.

Writes `gpu_check.json` and `gpu_check.md` to `--out` after every check. Exits 1 when a check of
sections 1-3 fails or raises, 2 on bad arguments, else 0 (a missed speed goal is reported, not fatal).
`--smoke --device cpu` runs every section at tiny sizes (the test suite does).

Usage: python benchmarks/gpu_check.py [--out DIR] [--device cuda] [--budget 330] [--smoke]
       (on a bare GPU machine: bash benchmarks/gpu_check.sh, which also sets up Python)
"""

from __future__ import annotations

import argparse
import gc
import os
import shlex
import sys
import tempfile
import time
from pathlib import Path

import torch
from cuda_checks.correctness import check_correctness
from cuda_checks.plan import Plan, full_plan, smoke_plan
from cuda_checks.report import environment, markdown, write_json
from cuda_checks.runner import Budget, Check, Recorder, run_section
from cuda_checks.speed import check_compile, check_speed, goals
from cuda_checks.training import check_torchrun, check_training

SECTIONS = ("correctness", "training", "distributed", "speed", "compile")
TOLERANCES = {"fp32": 1e-3, "fp16": 2e-2, "bf16": 5e-2}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=os.environ.get("OUT") or "benchmarks/gpu_check",
                   help="results folder (default $OUT, else benchmarks/gpu_check)")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu", help="cuda, cuda:N or cpu")
    p.add_argument("--smoke", action="store_true", help="every section at tiny sizes (CPU test suite)")
    p.add_argument("--budget", type=float, default=None, help="seconds for all sections (default 330, smoke 120)")
    p.add_argument("--sections", nargs="+", choices=SECTIONS, default=list(SECTIONS), help="sections to run")
    for name, tol in TOLERANCES.items():
        p.add_argument(f"--tol-{name}", type=float, default=tol,
                       help=f"{name} tolerance: raw outputs over their largest magnitude, scores, and boxes as a "
                            f"fraction of the input side (default {tol:g})")
    p.add_argument("--setup-seconds", type=float, default=None, help="set-up time to report (gpu_check.sh)")
    p.add_argument("--setup-note", default=None, help="how the set-up went (gpu_check.sh)")
    return p.parse_args(argv)


def command_line(argv: list[str]) -> str:
    """The command that repeats this run (the set-up figures that gpu_check.sh passes left out)."""
    kept, drop_next = [], False
    for arg in argv:
        if drop_next:
            drop_next = False
        elif arg.startswith("--setup-"):
            drop_next = "=" not in arg  # its value follows
        else:
            kept.append(arg)
    return shlex.join(["python", "benchmarks/gpu_check.py", *kept])


def run_sections(args: argparse.Namespace, plan: Plan, recorder: Recorder, budget: Budget, work: Path) -> None:
    tolerances = {name: getattr(args, f"tol_{name}") for name in TOLERANCES}
    bodies = {
        "correctness": lambda rec: check_correctness(plan, args.device, tolerances, rec),
        "training": lambda rec: check_training(plan, args.device, work, rec),
        "distributed": lambda rec: check_torchrun(plan, args.device, work, rec, timeout_s=min(budget.left(), 240)),
        "speed": lambda rec: check_speed(plan, args.device, rec, budget),
        "compile": lambda rec: check_compile(plan, args.device, rec),
    }
    for section in SECTIONS:
        if section not in args.sections:
            recorder.add(Check(section, "all", "skipped", reason="not among --sections"))
            continue
        run_section(section, bodies[section], recorder, budget, plan.need_s.get(section, 0))
        gc.collect()
        if torch.cuda.is_available():  # hand the cached blocks back: the torchrun process needs some
            torch.cuda.empty_cache()


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        print(f"--device {args.device}: this PyTorch ({torch.__version__}) sees no CUDA device", file=sys.stderr)
        return 2
    plan = smoke_plan() if args.smoke else full_plan()
    budget = Budget(args.budget or (120 if args.smoke else 330))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"schema": "transvisdrone-gpu-check/1", "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
              "command": command_line(argv if argv is not None else sys.argv[1:]),
              "smoke": args.smoke, "environment": environment(args.device),
              "setup": {"seconds": args.setup_seconds, "note": args.setup_note}, "budget_s": budget.seconds,
              "tolerances": {name: getattr(args, f"tol_{name}") for name in TOLERANCES}}

    def save(checks: list[Check]) -> None:
        report.update(elapsed_s=round(budget.seconds - budget.left(), 1), goals=goals(checks),
                      failed=[f"{c.section}/{c.name}" for c in recorder.failed()])
        report["exit_status"] = 1 if report["failed"] else 0
        write_json(out / "gpu_check.json", report, checks)
        (out / "gpu_check.md").write_text(markdown(report, checks))

    recorder = Recorder(save)
    with tempfile.TemporaryDirectory(prefix="gpu_check_") as work:
        run_sections(args, plan, recorder, budget, Path(work))
    save(recorder.checks)
    for c in recorder.checks:
        print(f"{c.section:>12} {c.name:<42} {c.status}" + (f"  ({c.reason.splitlines()[0][:100]})" if c.reason
                                                             and c.status != "pass" else ""))
    print(f"wrote {out / 'gpu_check.json'} and {out / 'gpu_check.md'}")
    return report["exit_status"]


if __name__ == "__main__":
    sys.exit(main())
