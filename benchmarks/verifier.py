"""The detection verifier (`transvisdrone.models.verifier`) on the real Svanström validation split.

The shipped verifier's recipe (about 12 minutes of harvest and 5 of training on this 2-core CPU):

    transvisdrone verifier harvest --weights runs/ablation/soup-r123/best.safetensors \
        --data configs/svanstrom.yaml --out runs/verifier/crops.npz
    transvisdrone verifier train runs/verifier/crops.npz --out runs/verifier/verifier.safetensors
    transvisdrone verifier train runs/verifier/crops.npz --frames 1 --out runs/verifier/verifier-t1.safetensors
    python benchmarks/verifier.py evaluate runs/verifier/verifier.safetensors \
        --weights runs/ablation/soup-r123/best.safetensors            # row soup-r123-verified
    python benchmarks/verifier.py fps runs/verifier/verifier.safetensors \
        --weights runs/ablation/soup-r123/best.safetensors

`evaluate` scores the validation split as `benchmarks/ablation.py evaluate` does (the video
frames decoded from the source files, so that the verifier crops them at full detail), the
detector alone and the detector with the verifier in the same pass; the verified row joins the
ablation table's rows (`benchmarks/ablation/results/NAME.json`), the detector's goes beside the
verifier (`RESULTS/NAME-detector.json`, with both rows' detections as predictions files).
`fps` adds the single-stream frame rate with and without the verifier, measured one after the
other (on an idle machine).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from tqdm import tqdm

from transvisdrone.api import Detector
from transvisdrone.data.clips import clip_indices
from transvisdrone.engine.evaluation import detect_video, eval_settings, scored_frames
from transvisdrone.inference.verify import verify
from transvisdrone.metrics.frames import FramePredictions, FrameTruth
from transvisdrone.metrics.predictions_file import write_predictions_file
from transvisdrone.models.verifier import ClipVerifier, VerifierConfig
from transvisdrone.weights.format import inference_setup
from transvisdrone.weights.verifier_file import load_verifier

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from ablation import (  # noqa: E402
    DATA_CONFUSER_CLASSES,
    DRONE,
    first_visible_drone_video,
    format_false_alarms,
    format_table,
    is_confuser,
    score,
    stream_fps,
    validation_videos,
    visible_frames,
)

ROWS = ROOT / "benchmarks/ablation/results"


def evaluate_split(model: ClipVerifier, weights: Path, every: int, name: str, results: Path,
                   augment: bool = False, rows_dir: Path = ROWS) -> None:
    """Score the val split with the detector alone and with `model`, in one pass over the videos."""
    detector = Detector.from_weights(weights, verifier=False)
    settings = eval_settings(img_size=inference_setup(weights).img_size, classes=(DRONE,), augment=augment)
    videos = validation_videos(native=True)
    objects = {v.name: v for v in validation_videos(DATA_CONFUSER_CLASSES) if is_confuser(v.name)}
    truths, alone, checked = [], [], []
    seconds = {"detector": 0.0, "verifier": 0.0}
    for video in tqdm(videos, unit="video"):
        frames = scored_frames(video, every)
        begin = time.perf_counter()
        detections, _ = detect_video(detector, video, frames, settings)
        seconds["detector"] += time.perf_counter() - begin
        for frame, det in zip(frames, detections, strict=True):
            truths.append(FrameTruth(video.name, frame, *video.boxes(frame)))
            alone.append(FramePredictions(video.name, frame, det.boxes_xyxy, det.scores, det.classes))
            clip = [video.frame(i) for i in clip_indices(frame, detector.cfg.num_frames)]
            begin = time.perf_counter()
            kept = verify(model, clip, det, settings.conf)
            checked.append(FramePredictions(video.name, frame, kept.boxes_xyxy, kept.scores, kept.classes))
            seconds["verifier"] += time.perf_counter() - begin
        video.reader.release()
    common = {"every": every, "img_size": settings.img_size, "num_frames": detector.cfg.num_frames, "fps": None,
              "augment": augment, "verifier": model.cfg.to_dict(), "seconds": seconds}
    rows = {f"{name}-detector": {**common, **score(truths, alone, objects)},
            name: {**common, **score(truths, checked, objects)}}
    results.mkdir(parents=True, exist_ok=True)
    rows_dir.mkdir(parents=True, exist_ok=True)
    (results / f"{name}-detector.json").write_text(json.dumps(rows[f"{name}-detector"], indent=1))
    (rows_dir / f"{name}.json").write_text(json.dumps(rows[name], indent=1))
    fps = {v.name: float(v.fps) for v in videos if v.fps}
    write_predictions_file(results / f"{name}-detector.predictions.json", truths, alone, fps)
    write_predictions_file(results / f"{name}.predictions.json", truths, checked, fps)
    print(format_table(rows))
    print(format_false_alarms(rows))
    print(f"seconds: detector {seconds['detector']:.0f}, verifier {seconds['verifier']:.0f}")


def measure_fps(model: ClipVerifier, weights: Path, name: str) -> None:
    """Single-stream FPS on the frames `ablation.py fps` times, at their own resolution (the verifier
    crops the source frames), without and with the verifier, one after the other; written into the
    verified row beside, not in, its FPS column."""
    frames = visible_frames(native=True)
    detector = Detector.from_weights(weights, verifier=False)
    alone = stream_fps(detector, frames, inference_setup(weights).img_size)
    checked = stream_fps(detector, frames, inference_setup(weights).img_size, verifier=model)
    row = json.loads((ROWS / f"{name}.json").read_text())
    # frames at the source size, unlike the table's FPS column (320 px cached frames): kept apart
    row.update({"fps_source_frames": checked, "fps_source_frames_detector_alone": alone,
                "fps_video": first_visible_drone_video(native=True).name})
    (ROWS / f"{name}.json").write_text(json.dumps(row, indent=1))
    print(f"{row['fps_video']} ({frames[0].shape[1]}x{frames[0].shape[0]}): detector alone {alone:.1f} frames/s, "
          f"with the verifier {checked:.1f} ({checked / alone:.2f} of it)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for command in ("evaluate", "fps"):
        p = sub.add_parser(command)
        p.add_argument("verifier", type=Path, help="verifier file (transvisdrone verifier train)")
        p.add_argument("--weights", required=True, type=Path, help="the detector it was trained on")
        p.add_argument("--name", help="the verified row (default: the weights' folder name + -verified)")
        p.add_argument("--threads", type=int, default=2 if command == "evaluate" else 1)
        if command == "evaluate":
            p.add_argument("--every", type=int, default=60, help="score every k-th frame of the val split")
            p.add_argument("--power", type=float, help="power of the verifier's probability in the fused score "
                           "(default: its file's)")
            p.add_argument("--augment", action="store_true", help="the detector with flip test-time augmentation")
            p.add_argument("--rows", type=Path, default=ROWS, help="folder of the verified row (default: the "
                           "ablation table's)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model = load_verifier(args.verifier)
    name = args.name or f"{args.weights.parent.name}-verified"
    if args.command == "evaluate":
        if args.power is not None:
            model.cfg = VerifierConfig(**{**model.cfg.to_dict(), "power": args.power})
        evaluate_split(model, args.weights, args.every, name, args.verifier.parent / "results", args.augment,
                       args.rows)
    else:
        measure_fps(model, args.weights, name)


if __name__ == "__main__":
    main()
