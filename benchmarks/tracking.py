"""Tracking on a moving camera: ByteTrack with and without camera-motion compensation, scored with py-motmetrics.

The shipped detector (every default, verifier included) streams the first `--max-frames` frames of each
labelled drone video of a split once; each frame's detections (down to the tracker's low threshold) and the
camera's motion estimate (`stream.camera_motion.CameraMotion`, timed) are kept, and both trackers run on the
same detections, `ByteTracker.for_threshold(0.25)` as `detect --track` runs it, with and without the
estimates. Scored per video and pooled with py-motmetrics (MIT; its IoU helper is not numpy-2 ready, so the
distances are computed here): IDF1, ID switches, MOTA, at IoU 0.5, the hypotheses being the written
detections (scored at least 0.25) with a confirmed track (a tentative track's first frame, id -1, is none).
Each video holds one drone, so a new id on it is a switch. "Moving" videos are those whose median
estimated camera shift is above 1 px a frame.

    OMP_NUM_THREADS=1 python benchmarks/tracking.py --split val --max-frames 150 --out benchmarks/tracking.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from transvisdrone.api import Detector
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split
from transvisdrone.metrics.match import pairwise_iou
from transvisdrone.stream.camera_motion import CameraMotion
from transvisdrone.stream.tracker import ByteTracker

ROOT = Path(__file__).resolve().parents[1]
METRICS = ["idf1", "num_switches", "mota", "num_frames", "num_objects", "num_misses", "num_false_positives"]
CONF = 0.25


def record(detector: Detector, video, max_frames: int) -> dict:
    """One video streamed once: per frame the detections, the camera warp (or None) and the truth."""
    engine, _ = detector.stream_engine(conf=CONF, track=True)
    motion = CameraMotion()
    frames, motion_s, detect_s = [], 0.0, 0.0
    for k in range(min(max_frames, video.num_frames)):
        image = video.frame(k)
        start = time.perf_counter()
        detections = engine(image)
        detect_s += time.perf_counter() - start
        start = time.perf_counter()
        warp = motion(image)
        motion_s += time.perf_counter() - start
        frames.append((detections, warp, video.boxes(k)[0]))
    return {"frames": frames, "motion_s": motion_s, "detect_s": detect_s}


def track(frames: list, compensated: bool):
    """An accumulator of one tracker's run over a recorded video."""
    import motmetrics as mm

    tracker = ByteTracker.for_threshold(CONF)
    acc = mm.MOTAccumulator(auto_id=True)
    for k, (detections, warp, truth) in enumerate(frames):
        kept, ids = tracker.update(detections, k, warp=warp if compensated else None)
        keep = (kept.scores >= CONF) & (ids > 0)
        boxes, ids = kept.boxes_xyxy[keep], ids[keep]
        truth = np.asarray(truth, np.float64).reshape(-1, 4)
        iou = pairwise_iou(truth, np.asarray(boxes, np.float64).reshape(-1, 4))
        distance = np.where(iou >= 0.5, 1.0 - iou, np.nan)
        acc.update(list(range(1, len(truth) + 1)), ids.tolist(), distance)
    return acc


def main(argv: list[str] | None = None) -> int:
    import motmetrics as mm

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT / "configs" / "svanstrom-3way.yaml")
    parser.add_argument("--split", default="val")
    parser.add_argument("--max-frames", type=int, default=150)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "tracking.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    detector = Detector.from_weights(None)
    videos = [v for v in load_split(load_dataset_spec(args.data), args.split) if "DRONE" in v.name]
    rows, accs = [], {False: [], True: []}
    motion_s = detect_s = 0.0
    for video in tqdm(videos, unit="video"):
        recorded = record(detector, video, args.max_frames)
        video.reader.release()
        motion_s, detect_s = motion_s + recorded["motion_s"], detect_s + recorded["detect_s"]
        shifts = [float(np.hypot(*w[:, 2])) for _, w, _ in recorded["frames"] if w is not None]
        row = {"video": video.name, "frames": len(recorded["frames"]),
               "estimated": len(shifts), "median_shift_px": float(np.median(shifts)) if shifts else 0.0}
        for compensated in (False, True):
            acc = track(recorded["frames"], compensated)
            accs[compensated].append(acc)
            summary = mm.metrics.create().compute(acc, metrics=METRICS, name=video.name)
            row["with" if compensated else "without"] = {m: float(summary[m].iloc[0]) for m in METRICS}
        rows.append(row)
    moving = [i for i, r in enumerate(rows) if r["median_shift_px"] > 1.0]
    pooled = {}
    for group, members in (("all", range(len(rows))), ("moving", moving)):
        for compensated in (False, True):
            summary = mm.metrics.create().compute_many([accs[compensated][i] for i in members], metrics=METRICS,
                                                        names=[rows[i]["video"] for i in members],
                                                        generate_overall=True)
            pooled[f"{group}/{'with' if compensated else 'without'}"] = {
                m: float(summary.loc["OVERALL", m]) for m in METRICS}
    result = {"split": args.split, "max_frames": args.max_frames, "videos": len(rows), "moving_videos": len(moving),
              "motion_share_of_frame_time": motion_s / (motion_s + detect_s), "motion_ms_per_frame":
              1000 * motion_s / sum(r["frames"] for r in rows), "pooled": pooled, "per_video": rows}
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    for key, value in pooled.items():
        print(f"{key:16s} IDF1 {value['idf1']:.3f}  ID switches {value['num_switches']:.0f}  MOTA {value['mota']:.3f}")
    print(f"camera motion: {result['motion_ms_per_frame']:.1f} ms a frame, "
          f"{100 * result['motion_share_of_frame_time']:.1f}% of the frame time; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
