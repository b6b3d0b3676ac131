"""The verifier's score power on a split, from two predictions files of one detector: alone and verified.

A verified detection's score is `s * p ** power` (`transvisdrone.inference.verify.fuse_scores`), `s` the
detector's score and `p` the verifier's probability. With the detector's predictions alone
(`val --no-verifier`) and verified at power 1 (`val --verifier FILE`, a file of power 1), both of the same
frames, `p = fused / s` for every box the verified pass kept, matched by its corners; this rescores the
split at other powers without running either network again. Boxes the verified pass dropped (fused score
under its `--conf`, 0.001 by default, or past the verifier's top 20) stay dropped: at powers under 1 a few
of them would come back, all far below any operating threshold.

    transvisdrone val --weights W --no-verifier --data configs/svanstrom-3way.yaml --split val --every 8 \\
        --no-cache --out runs/levers/wise-ft-noverifier-val8
    python benchmarks/verifier_power.py runs/levers/wise-ft-noverifier-val8/predictions.json \\
        runs/levers/wise-ft-vinv-val8/predictions.json --powers 0.5 1 1.5 2 3 --out power-val8.json
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ablation import score  # noqa: E402

from transvisdrone.metrics.frames import FramePredictions  # noqa: E402
from transvisdrone.metrics.predictions_file import read_predictions_file  # noqa: E402


def detector_and_verifier_scores(alone: FramePredictions, verified: FramePredictions) -> tuple[np.ndarray, np.ndarray]:
    """(s, p), each Array[N] float64: the detector's score and the verifier's probability of each of the
    `verified` frame's N boxes, found among the detector's own boxes of that frame by their corners (the
    same detector, so the same floats)."""
    own = np.asarray(alone.boxes_xyxy, np.float64).reshape(-1, 4)
    s, p = np.zeros(len(verified.scores)), np.zeros(len(verified.scores))
    for n, box in enumerate(np.asarray(verified.boxes_xyxy, np.float64).reshape(-1, 4)):
        same = np.flatnonzero(np.abs(own - box).max(axis=1) < 1e-3)
        if not len(same):
            raise SystemExit(f"{verified.video} frame {verified.frame}: verified box {box.tolist()} is not among "
                             "the detector's own boxes: the two files are not of one detector on one frame list")
        s[n] = float(alone.scores[same[0]])
        p[n] = min(float(verified.scores[n]) / max(s[n], 1e-12), 1.0)
    return s, p


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("alone", type=Path, help="predictions.json of the detector alone (val --no-verifier)")
    parser.add_argument("verified", type=Path, help="predictions.json of the same detector verified at power 1")
    parser.add_argument("--powers", type=float, nargs="+", default=[0.5, 1.0, 1.5, 2.0, 3.0])
    parser.add_argument("--out", type=Path, help="write the rows (one per power) to this JSON file")
    args = parser.parse_args()
    alone, verified = read_predictions_file(args.alone), read_predictions_file(args.verified)
    by_frame = {frame.key: frame for frame in alone.predictions}
    missing = [frame.key for frame in verified.predictions if frame.key not in by_frame]
    if missing:
        raise SystemExit(f"{args.alone}: no frame {missing[0][1]} of {missing[0][0]} ({len(missing)} frames "
                         f"of {args.verified} missing)")
    pairs = [(by_frame[frame.key], frame) for frame in verified.predictions]
    scores = [detector_and_verifier_scores(a, v) for a, v in pairs]
    rows = {}
    print(f"{'power':>6} {'COCO AP50':>10} {'11-pt':>7} {'P':>6} {'R':>6} {'FPPI@0.25':>10}")
    for power in args.powers:
        rescored = [replace(v, scores=(s * p ** power).astype(np.float32))
                    for (_, v), (s, p) in zip(pairs, scores, strict=True)]
        row = score(verified.truths, rescored)
        rows[str(power)] = row
        print(f"{power:6.2f} {row['ap50_coco']:10.3f} {row['ap50']:7.3f} {row['precision']:6.3f} "
              f"{row['recall']:6.3f} {row['fppi_confusers']:10.4f}")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))
        print(f"rows: {args.out}")


if __name__ == "__main__":
    main()
