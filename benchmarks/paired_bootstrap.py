"""How sure a difference between two detectors on one split is: a paired bootstrap over its videos.

Two predictions files of the same scored frames (`val --out`, `peer_yolov8.py predict`) are compared in
COCO AP50 and in false alarms per confuser frame at confidence 0.25 (`ablation.FPPI_CONF`). Each draw
takes videos with replacement, the drone videos and the confuser videos apart so that every draw keeps
the split's mix, and scores both files on the same drawn videos: frames of one video are not
independent, videos are. Matching is per frame (IoU 0.5, greedy by score), so each video's matches are
computed once and a draw only pools them again; on all videos once each the AP50 is exactly
`protocol.py score`'s.

    python benchmarks/paired_bootstrap.py runs/wallclock/t5-verified-val8/predictions.json \\
        runs/wallclock/t1-verified-val8/predictions.json --draws 2000 --out benchmarks/protocol/bootstrap/F.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ablation import FPPI_CONF, is_confuser  # noqa: E402

from transvisdrone.commands.options import positive_int  # noqa: E402
from transvisdrone.metrics.ap import ap_coco101, precision_recall  # noqa: E402
from transvisdrone.metrics.frames import FramePredictions, FrameTruth, pair_frames  # noqa: E402
from transvisdrone.metrics.match import match_frame  # noqa: E402
from transvisdrone.metrics.predictions_file import read_predictions_file  # noqa: E402

DRONE = 0


class VideoMatches(NamedTuple):
    """One video's drone detections matched at IoU 0.5: `scores` Array[N] float64, `tp` Array[N] bool,
    `targets` its drone boxes, `frames` its scored frames; for a confuser video (`confuser`),
    `false_alarms` counts its detections at `FPPI_CONF` or more, every one of them false."""

    scores: np.ndarray
    tp: np.ndarray
    targets: int
    frames: int
    confuser: bool
    false_alarms: int


def video_matches(truths: list[FrameTruth], predictions: list[FramePredictions]) -> dict[str, VideoMatches]:
    """The drone-class matches of every video of one predictions file, by video name."""
    grouped: dict[str, list[tuple[np.ndarray, np.ndarray, int]]] = {}
    for truth, pred in pair_frames(truths, predictions):
        keep, gt = pred.classes == DRONE, truth.classes == DRONE
        tp, _ = match_frame(truth.boxes_xyxy[gt], truth.classes[gt], pred.boxes_xyxy[keep], pred.scores[keep],
                            pred.classes[keep], np.array([0.5]))
        grouped.setdefault(truth.video, []).append((pred.scores[keep].astype(np.float64), tp[:, 0], int(gt.sum())))
    out = {}
    for video, frames in grouped.items():
        scores = np.concatenate([s for s, _, _ in frames])
        confuser = is_confuser(video)
        out[video] = VideoMatches(scores, np.concatenate([t for _, t, _ in frames]), sum(n for _, _, n in frames),
                                  len(frames), confuser, int((scores >= FPPI_CONF).sum()) if confuser else 0)
    return out


def pooled_scores(videos: list[VideoMatches]) -> tuple[float, float]:
    """(COCO AP50, false alarms per confuser frame) of the drawn videos, repeats counted as often as drawn."""
    scores = np.concatenate([v.scores for v in videos])
    order = np.argsort(-scores, kind="stable")
    tp = np.concatenate([v.tp for v in videos])[order]
    targets = sum(v.targets for v in videos)
    ap = 0.0
    if targets and len(tp):
        precision, recall = precision_recall(tp[:, None], targets)
        ap = ap_coco101(recall[:, 0], precision[:, 0])
    confuser_frames = sum(v.frames for v in videos if v.confuser)
    return float(ap), sum(v.false_alarms for v in videos) / max(confuser_frames, 1)


def paired_bootstrap(a: dict[str, VideoMatches], b: dict[str, VideoMatches], draws: int,
                     seed: int = 0) -> dict[str, object]:
    """Point estimates of both files on all videos and the bootstrap distribution of `a - b`; `a` and `b`
    hold the same videos (`main` checks that they score the same frames)."""
    names = sorted(a)
    groups = [[n for n in names if a[n].confuser], [n for n in names if not a[n].confuser]]
    rng = np.random.default_rng(seed)
    diffs = np.zeros((draws, 2))
    for d in range(draws):
        drawn = [n for group in groups for n in rng.choice(group, size=len(group), replace=True)]
        ap_a, fa_a = pooled_scores([a[n] for n in drawn])
        ap_b, fa_b = pooled_scores([b[n] for n in drawn])
        diffs[d] = ap_a - ap_b, fa_a - fa_b
    point_a, point_b = pooled_scores([a[n] for n in names]), pooled_scores([b[n] for n in names])
    result = {"videos": len(names), "confuser_videos": len(groups[0]), "draws": draws, "seed": seed}
    for k, name in enumerate(("ap50_coco", "fppi_confusers")):
        low, high = np.percentile(diffs[:, k], [2.5, 97.5])
        result[name] = {"a": point_a[k], "b": point_b[k], "a_minus_b": point_a[k] - point_b[k],
                        "interval_95": [float(low), float(high)], "share_a_higher": float((diffs[:, k] > 0).mean()),
                        "standard_error": float(diffs[:, k].std(ddof=1)) if draws > 1 else 0.0}
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("a", type=Path, help="predictions file of the first detector")
    parser.add_argument("b", type=Path, help="predictions file of the second, on the same frames")
    parser.add_argument("--draws", type=positive_int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="write the result as JSON here")
    args = parser.parse_args(argv)
    files = read_predictions_file(args.a), read_predictions_file(args.b)
    if {t.key for t in files[0].truths} != {t.key for t in files[1].truths}:
        raise SystemExit(f"{args.a} and {args.b} score different frames: a paired comparison needs the same ones")
    result = paired_bootstrap(*(video_matches(f.truths, f.predictions) for f in files), args.draws, args.seed)
    result.update(a=str(args.a), b=str(args.b))
    for name in ("ap50_coco", "fppi_confusers"):
        r = result[name]
        print(f"{name}: a {r['a']:.4f}, b {r['b']:.4f}, a - b {r['a_minus_b']:+.4f} "
              f"(95 % interval {r['interval_95'][0]:+.4f} to {r['interval_95'][1]:+.4f}, a higher in "
              f"{100 * r['share_a_higher']:.1f} % of {args.draws} draws over {result['videos']} videos)")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
        print(f"written: {args.out}")


if __name__ == "__main__":
    main()
