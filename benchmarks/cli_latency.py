"""How fast the command line answers `--help`: `transvisdrone --help` and every `COMMAND --help`
(and `COMMAND ACTION --help` for commands with actions), each in fresh Python processes.

Usage: python benchmarks/cli_latency.py [--runs 5] [--out benchmarks/cli_latency.json]
Each command line runs `--runs` times as `python -m transvisdrone ... --help` with this checkout's
`src` first on PYTHONPATH; the median, min and max wall-clock seconds are reported, with the heavy
modules (torch, cv2, matplotlib, scipy, numpy) that answering it imported.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "cv2", "matplotlib", "scipy", "numpy")
# Answers `--help` in-process (argparse exits) and prints which heavy modules that imported.
_PROBE = ("import sys\nfrom transvisdrone.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n"
          "    pass\nprint(' '.join(m for m in {heavy!r} if m in sys.modules), file=sys.stderr)\n")


def _env() -> dict[str, str]:
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT / "src"), os.environ.get("PYTHONPATH")) if p)
    return env


def command_lines() -> list[list[str]]:
    """Every command line to time, without the trailing `--help`: [], [COMMAND], [COMMAND, ACTION]."""
    sys.path.insert(0, str(ROOT / "src"))
    from transvisdrone.cli import build_parser

    def actions(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                return dict(action.choices)
        return {}

    lines: list[list[str]] = [[]]
    for name, sub in actions(build_parser()).items():
        lines.append([name])
        lines += [[name, action] for action in actions(sub)]
    return lines


def time_help(words: list[str], runs: int) -> dict[str, object]:
    """Median, min and max seconds of `python -m transvisdrone WORDS --help`, and its heavy imports."""
    argv = [sys.executable, "-m", "transvisdrone", *words, "--help"]
    seconds = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(argv, env=_env(), check=True, stdout=subprocess.DEVNULL)
        seconds.append(time.perf_counter() - start)
    probe = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY), *words, "--help"], env=_env(),
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return {"command": " ".join(["transvisdrone", *words, "--help"]), "median_s": round(statistics.median(seconds), 3),
            "min_s": round(min(seconds), 3), "max_s": round(max(seconds), 3),
            "heavy_imports": probe.stderr.split()}


def python_startup(runs: int) -> float:
    """Median seconds of a bare `python -c pass`: the floor under every row."""
    seconds = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        seconds.append(time.perf_counter() - start)
    return round(statistics.median(seconds), 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="runs per command line (default 5)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "cli_latency.json")
    args = parser.parse_args()
    rows = []
    for words in command_lines():
        rows.append(time_help(words, args.runs))
        print(f"{rows[-1]['median_s']:6.3f} s  {rows[-1]['command']}  {' '.join(rows[-1]['heavy_imports'])}")
    report = {"runs": args.runs, "python": platform.python_version(), "cpus": os.cpu_count(),
              "load_average": [round(v, 2) for v in os.getloadavg()], "python_startup_s": python_startup(args.runs),
              "slowest_median_s": max(r["median_s"] for r in rows), "commands": rows}
    args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print(f"slowest median {report['slowest_median_s']:.3f} s (python startup {report['python_startup_s']:.3f} s); "
          f"wrote {args.out}")


if __name__ == "__main__":
    main()
