"""The hostile-file fuzzer with a long budget: how many inputs it tried, how each entry point ended,
and every input that broke one (kept under --keep for a regression case in tests/hostile_regressions.py).

The suite runs the same property tests (`tests/weights/test_hostile_fuzz.py`) with a dozen
examples per strategy; this script runs them with `--examples` each and no fixed seed.

    python benchmarks/fuzz_hostile.py --examples 1000 --out benchmarks/fuzz/results.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _commit() -> str | None:
    """The checked-out commit the fuzzer ran on, where this is a git checkout."""
    done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return done.stdout.strip() or None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=1000, help="examples per strategy (default 1000)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "fuzz" / "results.json")
    args = parser.parse_args()
    if args.examples < 1:
        parser.error("--examples must be positive")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    report = args.out.with_suffix(".runs.json")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "TRANSVISDRONE_FUZZ_EXAMPLES": str(args.examples),
           "TRANSVISDRONE_FUZZ_REPORT": str(report)}
    start = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-p", "no:warnings", "-q",
                             str(ROOT / "tests" / "weights" / "test_hostile_fuzz.py")], cwd=ROOT, env=env,
                            capture_output=True, text=True)
    runs = json.loads(report.read_text()) if report.exists() else {}
    report.unlink(missing_ok=True)
    summary = {"examples_per_strategy": args.examples, "seconds": round(time.monotonic() - start),
               "pytest_exit": result.returncode, "pytest_tail": result.stdout.strip().splitlines()[-3:],
               "machine": platform.processor() or platform.machine(), "commit": _commit(), **runs}
    args.out.write_text(json.dumps(summary, indent=1) + "\n")
    print(f"{runs.get('cases', 0)} inputs, {runs.get('runs', 0)} entry-point runs in {summary['seconds']} s; "
          f"{len(runs.get('findings', []))} broke an entry point (pytest exit {result.returncode}) -> {args.out}")
    return 0 if result.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
