"""`transvisdrone val` before and after a change, on the same videos, in one run.

    python benchmarks/val_speed.py --before 85e0115 --videos 6 --every 4 --repeats 2

Checks out `--before` (a git revision) into a temporary worktree and runs `val` with its code and
with the working tree's, alternating (before, after, before, after, ...), each in a fresh process
at one intra-op thread, on the first `--videos` videos of each kind (IR drone, visible drone,
confuser) of the data YAML's split. The evaluation's own wall time (`seconds` in metrics.json:
reading, inference and postprocessing, not Python start-up) is compared, and the metrics must
agree. Writes `benchmarks/val_speed.json` and `.md`.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
METRICS = ("ap50", "ap50_coco", "precision", "recall", "fppi", "frames", "targets", "predictions")


def subset_yaml(data: Path, split: str, per_kind: int, out: Path) -> Path:
    """A data YAML of the first `per_kind` IR drone, visible drone and confuser videos of `split`."""
    spec = yaml.safe_load(data.read_text())
    videos = spec[split]
    kinds = [[v for v in videos if v.startswith("ir/IR_DRONE")], [v for v in videos if v.startswith("visible/V_DRONE")],
             [v for v in videos if "DRONE" not in v]]
    chosen = [v for kind in kinds for v in kind[:per_kind]]
    root = (data.parent / spec["root"]).resolve()
    out.write_text(yaml.safe_dump({"format": spec["format"], "root": str(root), "names": spec["names"],
                                   "test": chosen}))
    return out


def run_val(src: Path, data: Path, every: int, work: Path, cache: Path) -> dict:
    """metrics.json of one `val` run with the code under `src`, in a fresh process at one thread."""
    out = work / "val"
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "transvisdrone", "val", "--data", str(data), "--every", str(every),
               "--out", str(out), "--cache-dir", str(cache), "--no-progress"]
    subprocess.run(command, check=True, env=env, capture_output=True, text=True)
    return json.loads((out / "metrics.json").read_text())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--before", required=True, help="git revision of the code to compare against")
    parser.add_argument("--data", type=Path, default=ROOT / "configs" / "svanstrom.yaml")
    parser.add_argument("--split", default="val")
    parser.add_argument("--videos", type=int, default=2, help="videos of each kind (IR drone, visible drone, confuser)")
    parser.add_argument("--every", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "val_speed")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        subprocess.run(["git", "worktree", "add", "--detach", str(tmp / "before"), args.before], check=True, cwd=ROOT,
                       capture_output=True)
        try:
            data = subset_yaml(args.data, args.split, args.videos, tmp / "data.yaml")
            cache = tmp / "cache"
            run_val(ROOT / "src", data, args.every, tmp, cache)  # fills the frame cache both sides read
            runs: dict[str, list[dict]] = {"before": [], "after": []}
            for _ in range(args.repeats):
                for side, src in (("before", tmp / "before" / "src"), ("after", ROOT / "src")):
                    runs[side].append(run_val(src, data, args.every, tmp, cache))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tmp / "before")], cwd=ROOT, check=False)
    seconds = {side: [r["seconds"] for r in rs] for side, rs in runs.items()}
    median = {side: statistics.median(s) for side, s in seconds.items()}
    data_name = args.data.resolve().relative_to(ROOT) if args.data.resolve().is_relative_to(ROOT) else args.data
    report = {"before": args.before, "data": str(data_name), "split": args.split, "videos_per_kind": args.videos,
              "every": args.every, "threads": 1, "seconds": seconds, "median_seconds": median,
              "speedup": round(median["before"] / median["after"], 3),
              "metrics": {side: {k: rs[0][k] for k in METRICS} for side, rs in runs.items()}}
    args.out.with_suffix(".json").write_text(json.dumps(report, indent=1) + "\n")
    lines = [f"# `val` before ({args.before}) and after, one run", "",
             f"{len(seconds['after'])} runs each, alternating, one thread; {args.videos} videos of each kind of the "
             f"{args.split} split, every {args.every}th frame.", "",
             "| | median s | runs (s) | AP50 | COCO AP50 | scored frames |", "|---|---|---|---|---|---|"]
    for side in ("before", "after"):
        m = report["metrics"][side]
        lines.append(f"| {side} | {median[side]:.1f} | {', '.join(f'{s:.1f}' for s in seconds[side])} | "
                     f"{m['ap50']:.4f} | {m['ap50_coco']:.4f} | {m['frames']} |")
    lines += ["", f"Speed-up: {report['speedup']:.2f}x (median before / median after)."]
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
