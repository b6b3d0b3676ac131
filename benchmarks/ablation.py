"""The paper's ablations (Tables III, IV, VI) on the real Svanström validation split, with a peer.

Arms (one YAML each under `configs/recipes/ablations/`, all TransVisDrone-n from scratch, about 40 frames
per step, the same wall-clock budget): `t1` (single-frame YOLOv5n), `t3`, `t5`, `t5-inconsistent`
(per-frame augmentation draws), `t5-256` (a smaller input). The peer is Ultralytics YOLOv8n trained
from scratch on the same training frames for the same time (`benchmarks/peer_yolov8.py`, its own
optional environment, `YOLO_OFFLINE=1`).

    python benchmarks/ablation.py train --arms t5 t1 t5-inconsistent --hours 1   # concurrently
    python benchmarks/ablation.py evaluate runs/ablation/t5 runs/ablation/t1 --peer runs/peer/train/weights/last.pt
    python benchmarks/ablation.py fps runs/ablation/t5 runs/ablation/t1 --peer runs/peer/train/weights/last.pt
    python benchmarks/ablation.py table

`train` runs the arms side by side, one thread each, so that they share the machine alike.
`evaluate` scores run folders (and the peer) on every `--every`-th frame of the validation split,
drones and confusers together, one JSON per row under `benchmarks/ablation/results/`; `fps` adds
single-stream FPS, one model at a time (on an idle machine); `table`
prints the Markdown table of `benchmarks/NOTEBOOK.md`: AP50 (11-point, the paper's; and COCO
101-point), P/R at best F1, the false positives per frame on the bird/airplane/helicopter videos at
confidence 0.25, recall by box size, and single-stream FPS on this machine; and a second table of
where the false alarms fall (per confuser class, and the share on the confuser's own object, whose
box `configs/svanstrom-4class.yaml` reads from `NAME.objects.txt`). Only drone detections (class 0)
are scored, so a detector trained with the confusers as classes of their own is scored alike.
`evaluate --augment` and `fps --augment` score and time with flip test-time augmentation (rows
named `RUN-augment`); `evaluate --img N` scores at another input size than the trained one (rows
named `RUN-imgN`), how far a detector holds when its drones appear larger or smaller; a run
folder whose `best.safetensors` is an average of weights files (`transvisdrone average-weights`) is
scored as a row with no training budget of its own; a run trained on native-scale windows
(`data.native_windows`) is scored and timed at each video's own resolution, its val videos decoded
from the source files (its `img` cell reads `320 native`).
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from transvisdrone.api import Detector
from transvisdrone.data.config import default_cache_dir
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split
from transvisdrone.data.video import Video
from transvisdrone.engine.evaluation import eval_settings, evaluate_videos, scored_frames
from transvisdrone.metrics.evaluate import Curves, evaluate
from transvisdrone.metrics.frames import FramePredictions, FrameTruth
from transvisdrone.models.verifier import ClipVerifier
from transvisdrone.stream.engine import StreamingDetector
from transvisdrone.weights.format import inference_setup, read_metadata

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("t1", "t3", "t5", "t5-inconsistent", "t5-256")
DATA = "configs/svanstrom.yaml"
RECIPES = "configs/recipes/ablations"  # one YAML per arm
FPPI_CONF = 0.25
CACHE_MAX_SIDE = 320
PEER = "yolov8n-peer"
DRONE = 0  # class index of the drone in every data YAML of these benchmarks
DATA_CONFUSER_CLASSES = "configs/svanstrom-4class.yaml"  # the same videos, confuser objects labelled
OBJECT_MARGIN = 10.0  # px: a false alarm whose centre is this close to the confuser's box is on it
RECALL_AT_FPPI = (0.1, 0.01)  # false alarms per confuser frame at which recall is also reported
BUDGET_KEYS = ("epochs", "train_minutes", "clips", "frames_seen", "img_size", "num_frames", "consistent")


def train_arms(arms: list[str], hours: float, runs: Path) -> None:
    """Train `arms` concurrently (one thread each) for `hours` of wall-clock time into `runs/ARM`."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    jobs = []
    for arm in arms:
        cmd = [sys.executable, "-m", "transvisdrone", "train", "--data", DATA, "--config",
               f"{RECIPES}/{arm}.yaml", "--time", str(hours), "--device", "cpu", "--out", str(runs / arm)]
        print(" ".join(cmd[1:]))
        log = (runs / f"{arm}.log").open("w")
        jobs.append((arm, subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)))
    for arm, job in jobs:
        print(f"{arm}: exit {job.wait()}")


def is_confuser(name: str) -> bool:
    """Bird, airplane and helicopter videos of the Svanström data (names without DRONE)."""
    return "DRONE" not in name.upper()


def confuser_class(name: str) -> str:
    """`bird`, `airplane` or `helicopter`, from a confuser video's name (`ir/IR_BIRD_011`)."""
    return Path(name).name.split("_")[1].lower()


def on_object(box_xyxy: np.ndarray, objects_xyxy: np.ndarray, margin: float = OBJECT_MARGIN) -> bool:
    """Whether the centre of `box_xyxy` lies on one of `objects_xyxy` [n, 4], grown by `margin` px."""
    centre = (box_xyxy[:2] + box_xyxy[2:]) / 2
    return bool(((centre >= objects_xyxy[:, :2] - margin) & (centre <= objects_xyxy[:, 2:] + margin)).all(1).any())


def false_alarm_breakdown(confuser: list[FramePredictions], objects: dict[str, Video]) -> dict[str, object]:
    """False alarms (drone detections at FPPI_CONF) per frame by confuser class, and the share of
    them that sit on the confuser's own object, from the videos of `configs/svanstrom-4class.yaml`."""
    frames: dict[str, int] = {}
    alarms: dict[str, int] = {}
    on, total = 0, 0
    for p in confuser:
        kind = confuser_class(p.video)
        boxes = p.boxes_xyxy[p.scores >= FPPI_CONF]
        frames[kind] = frames.get(kind, 0) + 1
        alarms[kind] = alarms.get(kind, 0) + len(boxes)
        video = objects.get(p.video)
        known = video.boxes(p.frame)[0] if video is not None else np.zeros((0, 4), np.float32)
        on += sum(on_object(b, known) for b in boxes)
        total += len(boxes)
    return {"fppi_by_confuser": {k: alarms[k] / frames[k] for k in sorted(frames)},
            "false_alarms_on_object": on / total if total else None}


def camera(name: str) -> str:
    """`ir` or `visible`: the folder of a Svanström video (`ir/IR_DRONE_011`)."""
    return Path(name).parts[0]


def ap50_by_camera(truths: list[FrameTruth], predictions: list[FramePredictions]) -> dict[str, float]:
    """AP50 (11-point) of the thermal and of the visible videos apart, confuser videos included."""
    cameras = sorted({camera(t.video) for t in truths})
    return {c: evaluate([t for t in truths if camera(t.video) == c],
                        [p for p in predictions if camera(p.video) == c]).ap50 for c in cameras}


def recall_at_fppi(curves: Curves, confuser_scores: np.ndarray, confuser_frames: int, fppi: float) -> float:
    """Recall at the lowest confidence that keeps false alarms on the confuser frames to `fppi` per
    frame: an operating point that does not depend on how a detector's scores are scaled."""
    allowed = int(fppi * confuser_frames)
    ranked = np.sort(confuser_scores)[::-1]
    threshold = ranked[allowed] if len(ranked) > allowed else -1.0  # keep scores above it
    above = curves.confidence > threshold
    return float(curves.recall[above][-1]) if above.any() else 0.0


def score(truths: list[FrameTruth], predictions: list[FramePredictions],
          objects: dict[str, Video] | None = None) -> dict[str, object]:
    """The table's metrics of one detector's drone detections on the scored frames; `objects`
    (confuser videos by name, labelled with their own objects) locates the false alarms."""
    metrics = evaluate(truths, predictions)
    confuser = [p for p in predictions if is_confuser(p.video)]
    false_alarms = sum(int((p.scores >= FPPI_CONF).sum()) for p in confuser)
    confuser_scores = np.concatenate([p.scores for p in confuser]) if confuser else np.zeros(0)
    at_fppi = {str(f): recall_at_fppi(metrics.curves, confuser_scores, len(confuser), f) for f in RECALL_AT_FPPI}
    return {"ap50": metrics.ap50, "ap50_coco": metrics.ap50_coco, "precision": metrics.precision,
            "recall": metrics.recall, "conf_best_f1": metrics.conf_best_f1,
            "fppi_confusers": false_alarms / max(len(confuser), 1), "confuser_frames": len(confuser),
            **false_alarm_breakdown(confuser, objects or {}), "recall_at_fppi": at_fppi,
            "ap50_by_camera": ap50_by_camera(truths, predictions), "scored_frames": metrics.frames,
            "targets": metrics.targets, "recall_by_size": metrics.recall_by_size,
            "targets_by_size": metrics.targets_by_size}


def stream_fps(detector: Detector, frames: list[np.ndarray], img_size: int | None, augment: bool = False,
               verifier: ClipVerifier | None = None) -> float:
    """Frames per second of the streaming engine on `frames` (batch 1, after 10 warm-up frames), with
    `verifier` rescoring its detections."""
    engine = StreamingDetector.from_model(detector.model, img_size=img_size, conf=0.25, augment=augment,
                                          verifier=verifier)
    for frame in frames[:10]:
        engine(frame)
    begin = time.perf_counter()
    for frame in frames[10:]:
        engine(frame)
    return (len(frames) - 10) / (time.perf_counter() - begin)


def training_budget(run: Path) -> dict[str, object]:
    """Epochs, wall time and clips seen of a finished run, from its `results.csv` and `config.yaml`."""
    import yaml

    rows = list(csv.DictReader((run / "results.csv").open()))
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    clips = len(rows) * cfg["data"]["epoch_size"]
    return {"epochs": len(rows), "train_minutes": round(sum(float(r["seconds"]) for r in rows) / 60, 1),
            "clips": clips, "frames_seen": clips * cfg["model"]["num_frames"], "img_size": cfg["data"]["img_size"],
            "num_frames": cfg["model"]["num_frames"], "consistent": cfg["data"]["augment"]["consistent"]}


def arm_fps(run: Path, augment: bool = False) -> float:
    """Single-stream FPS of `run` on the timed frames (`visible_frames`): from the 320 px cache at its
    trained input size or, for a run on native windows, at full size and the frames' own size."""
    weights = run / "best.safetensors"
    native = inference_setup(weights).native_resolution
    return stream_fps(Detector.from_weights(weights, verifier=False), visible_frames(native),
                      None if native else inference_setup(weights).img_size, augment)


def peer_fps(weights: str, fps_frames: list[np.ndarray]) -> float:
    """Frames per second of Ultralytics' `predict` on single frames (after 10 warm-up frames)."""
    from ultralytics import YOLO

    model = YOLO(weights)
    for frame in fps_frames[:10]:
        model.predict(frame, imgsz=CACHE_MAX_SIDE, device="cpu", verbose=False)
    begin = time.perf_counter()
    for frame in fps_frames[10:]:
        model.predict(frame, imgsz=CACHE_MAX_SIDE, device="cpu", conf=0.25, verbose=False)
    return (len(fps_frames) - 10) / (time.perf_counter() - begin)


def row_name(run: Path, augment: bool, img_size: int | None = None) -> str:
    """The name of a run's row: the run folder's, with `-img{N}` when scored at an input size other
    than its own and `-augment` for flip test-time augmentation."""
    return run.name + (f"-img{img_size}" if img_size else "") + ("-augment" if augment else "")


def evaluate_arm(run: Path, videos: list, every: int, objects: dict[str, Video], out: Path,
                 augment: bool = False, img_size: int | None = None, native: bool = False) -> dict[str, object]:
    """Score `run` at its trained input size, or at `img_size` (the row's `img_size` then, its
    the weights' trained `img_size`), or with `native` at each video's own resolution (`videos` then
    read from the source files); a run folder that holds only its weights (its training log
    gone) keeps the training budget of its earlier row in `out`, and an average of weights files
    (`transvisdrone average-weights`), which has no training of its own, only its input size and
    clip length."""
    weights = run / "best.safetensors"
    detector = Detector.from_weights(weights, verifier=False)
    earlier = out / f"{run.name}.json"
    if "averaged_from" in read_metadata(weights):
        budget = {**dict.fromkeys(BUDGET_KEYS), "img_size": inference_setup(weights).img_size,
                  "num_frames": detector.cfg.num_frames}
    elif not (run / "results.csv").is_file() and earlier.is_file():
        budget = {k: json.loads(earlier.read_text())[k] for k in BUDGET_KEYS}
    else:
        budget = training_budget(run)
    if img_size:
        budget = {**budget, "trained_img_size": budget["img_size"], "img_size": img_size}
    # drone detections only: a detector trained with confuser classes (configs/svanstrom-4class.yaml)
    # also reports birds, airplanes and helicopters, which are no false alarms of a drone detector
    settings = eval_settings(img_size=None if native else budget["img_size"], classes=(DRONE,), augment=augment)
    result = evaluate_videos(detector, videos, every, settings, progress=True)
    return {**budget, "augment": augment, "native": native, **score(result.truths, result.predictions, objects)}


def evaluate_peer(weights: str, videos: list, every: int, objects: dict[str, Video]) -> dict[str, object]:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from peer_yolov8 import predict_videos  # Ultralytics: benchmark environment only

    frames = {v.name: scored_frames(v, every) for v in videos}
    predictions, _ = predict_videos(weights, videos, frames, img_size=CACHE_MAX_SIDE)
    truths = [FrameTruth(v.name, f, *v.boxes(f)) for v in videos for f in frames[v.name]]
    return {"img_size": CACHE_MAX_SIDE, "num_frames": 1, **score(truths, predictions, objects)}


def _fmt(value: object, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def format_table(results: dict[str, dict]) -> str:
    """The Markdown table of `results` (arm -> row)."""
    bins = next(iter(results.values()))["recall_by_size"].keys()
    head = ("| arm | T | img | epochs | train min | frames seen | AP50 (11-pt) | AP50 (COCO) | P | R | "
            f"FPPI confusers @{FPPI_CONF} | " + " | ".join(f"R {b} px" for b in bins) + " | FPS |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for arm, r in results.items():
        img = f"{r['img_size']} native" if r.get("native") else r["img_size"]
        cells = [arm, r["num_frames"], img, _fmt(r.get("epochs")), _fmt(r.get("train_minutes"), 1),
                 _fmt(r.get("frames_seen")), _fmt(r["ap50"]), _fmt(r["ap50_coco"]), _fmt(r["precision"]),
                 _fmt(r["recall"]), _fmt(r["fppi_confusers"], 4)]
        cells += [_fmt(r["recall_by_size"][b]) for b in bins] + [_fmt(r["fps"], 1)]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def format_false_alarms(results: dict[str, dict]) -> str:
    """The Markdown table of where the false alarms fall, for the rows that located them."""
    rows = {arm: r for arm, r in results.items() if "fppi_by_confuser" in r}
    if not rows:
        return ""
    kinds = sorted({k for r in rows.values() for k in r["fppi_by_confuser"]})
    cameras = sorted({c for r in rows.values() for c in r.get("ap50_by_camera", {})})
    head = ("| arm | " + " | ".join(f"FPPI {k} @{FPPI_CONF}" for k in kinds) + " | FPPI all | "
            "share on the confuser's own object | " + " | ".join(f"R @ FPPI {f}" for f in RECALL_AT_FPPI) + " | "
            + " | ".join(f"AP50 {c}" for c in cameras) + " |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for arm, r in rows.items():
        cells = [arm] + [_fmt(r["fppi_by_confuser"].get(k), 3) for k in kinds]
        cells += [_fmt(r["fppi_confusers"], 3), _fmt(r["false_alarms_on_object"], 2)]
        cells += [_fmt(r.get("recall_at_fppi", {}).get(str(f))) for f in RECALL_AT_FPPI]
        cells += [_fmt(r.get("ap50_by_camera", {}).get(c)) for c in cameras]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def validation_videos(data: str = DATA, native: bool = False) -> list[Video]:
    """The val split from the 320 px frame cache, or with `native` decoded from the source files at
    full resolution (a full-size cache of it would take tens of GB)."""
    if native:
        return load_split(load_dataset_spec(ROOT / data), "val", None)
    return load_split(load_dataset_spec(ROOT / data), "val", default_cache_dir(), cache_max_side=CACHE_MAX_SIDE)


def evaluate_runs(runs: list[Path], peer: str | None, every: int, out: Path, augment: bool = False,
                  img_size: int | None = None) -> None:
    """Score each run folder (and the peer's weights) on the validation split, the runs at their
    trained input size or at `img_size`; one JSON per row in `out`."""
    videos = validation_videos()
    objects = {v.name: v for v in validation_videos(DATA_CONFUSER_CLASSES) if is_confuser(v.name)}
    out.mkdir(parents=True, exist_ok=True)
    source_videos = functools.cache(lambda: validation_videos(native=True))  # opened once, if a run needs them

    def score_run(run: Path) -> dict[str, object]:
        native = inference_setup(run / "best.safetensors").native_resolution and not img_size
        return evaluate_arm(run, source_videos() if native else videos, every, objects, out, augment, img_size,
                            native)

    rows = [(row_name(run, augment, img_size), lambda run=run: score_run(run)) for run in runs]
    if peer:
        rows.append((PEER, lambda: evaluate_peer(peer, videos, every, objects)))
    for name, scored in rows:
        print(f"evaluating {name}", flush=True)
        row = {"every": every, "threads": torch.get_num_threads(), "fps": None, **scored()}
        (out / f"{name}.json").write_text(json.dumps(row, indent=1))
        print(format_table({name: row}), flush=True)


@functools.cache
def first_visible_drone_video(native: bool) -> Video:
    """The val video every FPS is timed on: the first visible drone video, from the 320 px cache or
    at full size."""
    return next(v for v in validation_videos(native=native) if Path(v.name).name.upper().startswith("V_DRONE"))


@functools.cache
def visible_frames(native: bool) -> list[np.ndarray]:
    """The first 110 frames of `first_visible_drone_video`."""
    video = first_visible_drone_video(native)
    return [video.frame(i) for i in range(min(110, video.num_frames))]


def measure_fps(runs: list[Path], peer: str | None, out: Path, augment: bool = False) -> None:
    """Add single-stream FPS to the rows in `out`, one model after the other (run on an idle machine)."""
    measured = {row_name(run, augment): lambda run=run: arm_fps(run, augment) for run in runs}
    if peer:
        measured[PEER] = lambda: peer_fps(peer, visible_frames(False))
    for name, fps in measured.items():
        row = json.loads((out / f"{name}.json").read_text())
        row["fps"] = fps()
        (out / f"{name}.json").write_text(json.dumps(row, indent=1))
        print(f"{name}: {row['fps']:.1f} frames/s", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train arms concurrently for a wall-clock budget")
    t.add_argument("--arms", nargs="+", choices=ARMS, default=list(ARMS))
    t.add_argument("--hours", type=float, default=1.0)
    t.add_argument("--runs", default="runs/ablation")
    e = sub.add_parser("evaluate", help="score run folders and the peer; one JSON per row")
    e.add_argument("runs", nargs="*", help="run folders (holding best.safetensors, config.yaml, results.csv)")
    e.add_argument("--every", type=int, default=60, help="score every k-th frame of the val split")
    e.add_argument("--peer", help="Ultralytics weights of the peer (benchmarks/peer_yolov8.py train)")
    e.add_argument("--threads", type=int, default=1)
    e.add_argument("--augment", action="store_true", help="flip test-time augmentation (rows named RUN-augment)")
    e.add_argument("--img", type=int, help="score the runs at this input size instead of their own "
                   "(rows named RUN-imgN; frames from the 320 px cache, so larger inputs are upscaled)")
    e.add_argument("--out", default="benchmarks/ablation/results")
    f = sub.add_parser("fps", help="add single-stream FPS to the rows (one model at a time, idle machine)")
    f.add_argument("runs", nargs="*")
    f.add_argument("--peer")
    f.add_argument("--threads", type=int, default=1)
    f.add_argument("--augment", action="store_true", help="flip test-time augmentation (rows named RUN-augment)")
    f.add_argument("--out", default="benchmarks/ablation/results")
    m = sub.add_parser("table", help="print the Markdown table of the JSON rows")
    m.add_argument("--results", default="benchmarks/ablation/results")
    m.add_argument("--order", nargs="*", default=[], help="row names in table order (others follow)")
    args = parser.parse_args()
    if args.command == "train":
        (ROOT / args.runs).mkdir(parents=True, exist_ok=True)
        train_arms(args.arms, args.hours, ROOT / args.runs)
    elif args.command in ("evaluate", "fps"):
        torch.set_num_threads(args.threads)
        runs = [Path(r) for r in args.runs]
        if args.command == "evaluate":
            if args.img and args.peer:
                parser.error("--img scores run folders only; score the peer (always at 320 px) in a call without it")
            evaluate_runs(runs, args.peer, args.every, ROOT / args.out, args.augment, args.img)
        else:
            measure_fps(runs, args.peer, ROOT / args.out, args.augment)
    else:
        files = {f.stem: json.loads(f.read_text()) for f in sorted((ROOT / args.results).glob("*.json"))}
        names = [n for n in args.order if n in files] + [n for n in files if n not in args.order]
        print(format_table({n: files[n] for n in names}))
        print("\n" + format_false_alarms({n: files[n] for n in names}))


if __name__ == "__main__":
    main()
