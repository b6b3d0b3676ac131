"""Post-training int8 quantization of an export's frame part with onnxruntime: the COCO AP50 it loses on
validation videos against the frames/s it wins, both measured in one run.

1. `transvisdrone export --frame-size 640x512` of the shipped weights (input 320x256, which the 320x256
   thermal frames get too), its verifier beside it.
2. Calibration: the frame part's inputs for the first `--calibration-frames` frames of training videos
   (never validation ones), as `detect` feeds them.
3. `onnxruntime.quantization.quantize_static` of the frame part (backbone + neck): QDQ, int8 weights per
   channel, uint8 activations, MinMax calibration. The temporal part (attention and head) stays fp32.
4. The first `--max-frames` frames of each validation video stream through the fp32 and the int8 export
   (`detect`'s engine, verifier on, conf 0.001 and NMS IoU 0.6 as `val`), alternating video by video, and
   their labelled frames are scored (COCO AP50, recall and precision at conf 0.25).

    OMP_NUM_THREADS=1 python benchmarks/int8.py --out benchmarks/int8.json
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from protocol import at_default_threshold  # noqa: E402

from transvisdrone.cli import main as cli  # noqa: E402
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split
from transvisdrone.engine.evaluation import scored_frames
from transvisdrone.export.onnx_backend import OnnxStreamBackend
from transvisdrone.metrics.frames import FramePredictions, FrameTruth
from transvisdrone.stream.engine import StreamingDetector
from transvisdrone.weights.verifier_file import load_verifier

ROOT = Path(__file__).resolve().parents[1]


class _Recording(OnnxStreamBackend):
    """The fp32 export, keeping every input its frame part is given (the calibration set)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)
        self.inputs: list[np.ndarray] = []

    def run_frame(self, frames: np.ndarray) -> list[np.ndarray]:
        self.inputs.append(frames.copy())
        return super().run_frame(frames)


def _engine(backend: OnnxStreamBackend) -> StreamingDetector:
    verifier = load_verifier(backend.verifier_file) if backend.verifier_file else None
    return StreamingDetector(backend, conf=0.001, iou=0.6, verifier=verifier, square=False)


def _calibration(manifest: Path, videos: list, frames: int) -> list[np.ndarray]:
    backend = _Recording(manifest)
    engine = _engine(backend)
    per_video = max(1, frames // len(videos))
    for video in videos:
        engine.reset()
        for k in range(min(per_video, video.num_frames)):
            engine(video.frame(k))
        video.reader.release()
    return backend.inputs[:frames]


def _quantize(manifest: Path, inputs: list[np.ndarray]) -> Path:
    """A copy of the export whose manifest names an int8 frame part; returns its manifest."""
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.items = iter(inputs)

        def get_next(self) -> dict[str, np.ndarray] | None:
            item = next(self.items, None)
            return None if item is None else {"frames": item}

    info = json.loads(manifest.read_text())
    folder = manifest.parent
    frame = folder / info["files"]["frame"]
    prepared = folder / "frame.prepared.onnx"
    quant_pre_process(str(frame), str(prepared))
    int8 = folder / frame.name.replace(".frame.onnx", ".frame-int8.onnx")
    quantize_static(str(prepared), str(int8), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)
    info["files"]["frame"] = int8.name
    out = folder / manifest.name.replace(".onnx.json", "-int8.onnx.json")
    out.write_text(json.dumps(info, indent=2))
    return out


def _score(manifests: dict[str, Path], videos: list, max_frames: int) -> dict[str, dict]:
    truths: list[FrameTruth] = []
    predictions: dict[str, list[FramePredictions]] = {name: [] for name in manifests}
    seconds, streamed = dict.fromkeys(manifests, 0.0), 0
    engines = {name: _engine(OnnxStreamBackend(path)) for name, path in manifests.items()}
    for video in videos:
        count = min(max_frames, video.num_frames)
        labelled = [k for k in scored_frames(video, 1) if k < count]
        images = [video.frame(k) for k in range(count)]
        video.reader.release()
        streamed += count
        for name, engine in engines.items():  # one video through each export in turn: the same load on both
            engine.reset()
            start = time.perf_counter()
            found = [engine(image) for image in images]
            seconds[name] += time.perf_counter() - start
            predictions[name] += [FramePredictions(video.name, k, found[k].boxes_xyxy, found[k].scores,
                                                   found[k].classes) for k in labelled]
        truths += [FrameTruth(video.name, k, *video.boxes(k)) for k in labelled]
    return {name: {**at_default_threshold(truths, predictions[name]), "frames_per_s": streamed / seconds[name]}
            for name in manifests}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT / "configs" / "svanstrom-3way.yaml")
    parser.add_argument("--videos", type=int, default=16, help="validation videos, every n-th of the split")
    parser.add_argument("--max-frames", type=int, default=120)
    parser.add_argument("--calibration-frames", type=int, default=64)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "int8.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    spec = load_dataset_spec(args.data)
    val = load_split(spec, "val")
    val = val[:: max(1, len(val) // args.videos)][: args.videos]
    train = load_split(spec, "train")
    train = [v for v in train if "DRONE" in v.name][:: 16][:8]
    work = Path(tempfile.mkdtemp(prefix="int8-"))
    try:
        assert cli(["export", "--frame-size", "640x512", "--out", str(work)]) == 0
        manifest = next(work.glob("*.onnx.json"))
        int8 = _quantize(manifest, _calibration(manifest, train, args.calibration_frames))
        scores = _score({"fp32": manifest, "int8": int8}, val, args.max_frames)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result = {"videos": [v.name for v in val], "calibration_videos": [v.name for v in train],
              "max_frames": args.max_frames, "scores": scores,
              "ap50_lost": scores["fp32"]["ap50_coco"] - scores["int8"]["ap50_coco"],
              "speed_ratio": scores["int8"]["frames_per_s"] / scores["fp32"]["frames_per_s"]}
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k not in ("videos", "calibration_videos")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
