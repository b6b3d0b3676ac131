"""Tracking on a moving camera: ByteTrack with and without camera-motion compensation, scored with py-motmetrics.

The shipped detector (every default, verifier included) streams the first `--max-frames` frames of each
labelled drone video of a split once; each frame's detections (down to the tracker's low threshold) and the
camera's motion estimate (`stream.camera_motion.CameraMotion`, timed) are kept, and both trackers run on the
same detections, `ByteTracker.for_threshold(0.25)` as `detect --track` runs it, with and without the
estimates. Scored per video and pooled with py-motmetrics (MIT; its IoU helper is not numpy-2 ready, so the
distances are computed here): IDF1, ID switches, MOTA, at IoU 0.5, the hypotheses being the written
detections (scored at least 0.25) with a confirmed track (a tentative track's first frame, id -1, is none).
Each video holds one drone, so a new id on it is a switch. "Moving" videos are those whose median
estimated camera shift is above 1 px a frame. `--shake S` sees every frame through a camera that shakes:
a window 2S px smaller per axis at an offset drawn uniformly in [0, 2S] per frame (seeded by the video's
name), the boxes moved with it (the split's videos were filmed from a fixed camera).

    OMP_NUM_THREADS=1 python benchmarks/tracking.py --split val --max-frames 300 --out benchmarks/tracking.json
    OMP_NUM_THREADS=1 python benchmarks/tracking.py --split val --max-frames 150 --shake 8 \
        --out benchmarks/tracking-shake8.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import zlib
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


def shake_offsets(name: str, count: int, shake: int) -> np.ndarray:
    """Array[count, 2] int: where a shaking camera's window lies in each frame, uniform in [0, 2 shake]
    per axis and frame, drawn from the video's name alone."""
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    return rng.integers(0, 2 * shake + 1, (count, 2)) if shake else np.zeros((count, 2), np.int64)


def shaken(image: np.ndarray, boxes: np.ndarray, offset: np.ndarray, shake: int) -> tuple[np.ndarray, np.ndarray]:
    """The frame as a camera shaken to `offset` sees it: a window 2 `shake` px smaller than the frame per
    axis at `offset`, and the boxes (Array[n, 4] xyxy) moved into it, clipped, those left outside dropped."""
    if not shake:
        return image, boxes
    h, w = image.shape[:2]
    x, y = int(offset[0]), int(offset[1])
    window = image[y:y + h - 2 * shake, x:x + w - 2 * shake]
    moved = np.asarray(boxes, np.float64).reshape(-1, 4) - [x, y, x, y]
    moved = np.clip(moved, 0, [w - 2 * shake, h - 2 * shake] * 2)
    return np.ascontiguousarray(window), moved[(moved[:, 2] - moved[:, 0] >= 2) & (moved[:, 3] - moved[:, 1] >= 2)]


def record(detector: Detector, video, max_frames: int, shake: int = 0) -> dict:
    """One video streamed once: per frame the detections, the camera warp (or None) and the truth, the
    frames seen through a camera shaking by up to `shake` px a frame (0: as filmed)."""
    engine, _ = detector.stream_engine(conf=CONF, track=True)
    motion = CameraMotion()
    frames, motion_s, detect_s = [], 0.0, 0.0
    count = min(max_frames, video.num_frames)
    offsets = shake_offsets(video.name, count, shake)
    for k in range(count):
        image, truth = shaken(video.frame(k), video.boxes(k)[0], offsets[k], shake)
        start = time.perf_counter()
        detections = engine(image)
        detect_s += time.perf_counter() - start
        start = time.perf_counter()
        warp = motion(image)
        motion_s += time.perf_counter() - start
        frames.append((detections, warp, truth))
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
    parser.add_argument("--shake", type=int, default=0,
                        help="see each video through a camera shaking by up to 2 x SHAKE px a frame (default 0)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "tracking.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    detector = Detector.from_weights(None)
    videos = [v for v in load_split(load_dataset_spec(args.data), args.split) if "DRONE" in v.name]
    rows, accs = [], {False: [], True: []}
    motion_s = detect_s = 0.0
    for video in tqdm(videos, unit="video"):
        recorded = record(detector, video, args.max_frames, args.shake)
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
    result = {"split": args.split, "max_frames": args.max_frames, "shake": args.shake, "videos": len(rows),
              "moving_videos": len(moving),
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
