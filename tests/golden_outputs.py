"""Golden outputs of every inference path, so that a redesign can prove it changes no number.

`compute_golden` runs the shipped weights on the first frames of a real visible video through
`Detector.predict` (with and without the shipped verifier), `Detector.stream`, the `detect` command
(PyTorch and an onnxruntime export) and `val` on two thermal videos, and scores a fixed
predictions file.
Run this file to record `golden/outputs.json` with the code as it is (the data folder as an absolute
path: the YAML it writes lives in a temporary folder):

    python tests/golden_outputs.py "$(realpath ../shared/data)"
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from transvisdrone.api import Detector
from transvisdrone.cli import main
from transvisdrone.metrics.frames import FramePredictions, FrameTruth
from transvisdrone.metrics.predictions_file import write_predictions_file
from transvisdrone.weights.format import shipped_weights
from transvisdrone.weights.verifier_file import shipped_verifier

GOLDEN = Path(__file__).parent / "golden" / "outputs.json"
CLIP = "svanstrom/visible/V_DRONE_001.mp4"  # 640x512: letterboxed, and cropped at source size by the verifier
VAL_VIDEOS = ("ir/IR_DRONE_001.mp4", "ir/IR_AIRPLANE_001.mp4")
FRAMES, IMG, CONF = 8, 320, 0.005


def _frames(video: Path, count: int) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(video))
    frames = [cap.read()[1] for _ in range(count)]
    cap.release()
    return frames


def _detections(results) -> list[dict]:
    return [{"boxes_xyxy": np.round(d.boxes_xyxy, 3).tolist(), "scores": np.round(d.scores, 5).tolist(),
             "classes": d.classes.tolist()} for d in results]


def _jsonl(path: Path) -> list[dict]:
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    return [{key: row[key] for key in ("frame", "boxes_xyxy", "scores", "classes")} for row in rows]


def fixed_predictions(path: Path) -> Path:
    """A predictions file drawn from a seeded generator: 40 frames, noisy hits, misses and false alarms."""
    rng = np.random.default_rng(2026)
    truths, predictions = [], []
    for frame in range(40):
        gt = rng.uniform(0, 300, (int(rng.integers(0, 3)), 2))
        gt = np.concatenate([gt, gt + rng.uniform(8, 40, gt.shape)], axis=1).astype(np.float32)
        hits = gt[rng.random(len(gt)) < 0.7] + rng.normal(0, 2, (1, 4)).astype(np.float32)
        false = rng.uniform(0, 300, (int(rng.integers(0, 2)), 2))
        false = np.concatenate([false, false + 12], axis=1).astype(np.float32)
        boxes = np.concatenate([hits, false]).astype(np.float32)
        scores = rng.uniform(0.05, 1.0, len(boxes)).astype(np.float32)
        truths.append(FrameTruth("v", frame, gt, np.zeros(len(gt), np.int64)))
        predictions.append(FramePredictions("v", frame, boxes, scores, np.zeros(len(boxes), np.int64)))
    return write_predictions_file(path, truths, predictions, {"v": 30.0})


METRIC_KEYS = ("ap50", "ap50_all_point", "ap50_coco", "ap50_95", "precision", "recall", "f1", "fppi", "frames",
               "targets", "predictions")


def _metrics(path: Path) -> dict:
    report = json.loads(path.read_text())
    return {key: report[key] for key in METRIC_KEYS}


def compute_golden(shared_data: Path, tmp: Path) -> dict:
    """Every path's outputs on the fixed inputs (see the module docstring)."""
    frames = _frames(shared_data / CLIP, FRAMES)
    alone = Detector.from_weights(shipped_weights(), verifier=None)
    verified = Detector.from_weights(shipped_weights(), verifier=shipped_verifier())
    golden = {
        "predict": _detections(alone.predict(frames, img_size=IMG, conf=CONF)),
        "predict_verified": _detections(verified.predict(frames, img_size=IMG, conf=CONF)),
        "stream": _detections(r.detections for r in alone.stream(frames, img_size=IMG, conf=CONF)),
        "stream_verified": _detections(r.detections for r in verified.stream(frames, img_size=IMG, conf=CONF)),
    }
    detect = ["detect", str(shared_data / CLIP), "--img", str(IMG), "--conf", str(CONF), "--max-frames",
              str(FRAMES), "--no-progress"]
    assert main([*detect, "--out", str(tmp / "detect")]) == 0
    golden["detect"] = _jsonl(tmp / "detect" / "V_DRONE_001.jsonl")
    assert main(["export", "--weights", str(shipped_weights()), "--img", str(IMG), "--frame-size", "640x512",
                 "--out", str(tmp / "onnx")]) == 0
    manifest = next((tmp / "onnx").glob("*.onnx.json"))
    assert main([*detect, "--backend", "onnxruntime", "--weights", str(manifest), "--out", str(tmp / "ort")]) == 0
    golden["detect_onnxruntime"] = _jsonl(tmp / "ort" / "V_DRONE_001.jsonl")
    data = tmp / "data.yaml"
    data.write_text(f"format: dogfight\nroot: {shared_data / 'svanstrom'}\nnames: [drone]\n"
                    f"test: {list(VAL_VIDEOS)}\n")
    assert main(["val", "--data", str(data), "--every", "50", "--out", str(tmp / "val"), "--cache-dir",
                 str(tmp / "cache"), "--no-progress"]) == 0
    golden["val"] = _metrics(tmp / "val" / "metrics.json")
    assert main(["val", "--predictions", str(fixed_predictions(tmp / "fixed.json")), "--out",
                 str(tmp / "rescored")]) == 0
    golden["predictions_file"] = _metrics(tmp / "rescored" / "metrics.json")
    return golden


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        outputs = compute_golden(Path(sys.argv[1]), Path(folder))
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(outputs, indent=1) + "\n")
    print(f"wrote {GOLDEN}")
