"""The detection verifier (`transvisdrone.verifier`) on the real Svanström videos.

    python benchmarks/verifier.py harvest --weights runs/ablation/soup-r123/best.safetensors --out runs/verifier
    python benchmarks/verifier.py train runs/verifier        # --frames 1: the single-frame ablation
    python benchmarks/verifier.py evaluate runs/verifier --weights runs/ablation/soup-r123/best.safetensors
    python benchmarks/verifier.py fps runs/verifier --weights runs/ablation/soup-r123/best.safetensors

`harvest` runs the detector on every `--every`-th frame of the train split, decoded from the source
files, and keeps a crop clip (the T frames at the video's own resolution) of each detection that is
clearly a drone (IoU >= 0.5 with a labelled box) or clearly not (IoU < 0.1), and of every labelled
drone box, shifted and resized at random as a detector's box would be. `train` fits the verifier
on them; `evaluate` scores the validation split as `benchmarks/ablation.py evaluate` does, the
detector alone and the detector with the verifier in the same pass (the verified row among the
ablation table's rows, `benchmarks/ablation/results/NAME.json`); `fps` adds the single-stream
frame rate with and without the verifier, measured one after the other (on an idle machine).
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
from transvisdrone.data.clips import clip_indices
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split
from transvisdrone.evaluation import EvalSettings, detect_video, scored_frames
from transvisdrone.metrics_frames import FramePredictions, FrameTruth
from transvisdrone.predictions_file import write_predictions_file
from transvisdrone.track import iou_matrix
from transvisdrone.verifier import (
    ClipVerifier,
    VerifierConfig,
    box_log_sides,
    crop_windows,
    crops_to_tensor,
    fuse_scores,
    load_verifier,
    save_verifier,
    verify,
)
from transvisdrone.weights import trained_img_size

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from ablation import (  # noqa: E402
    DATA,
    DATA_CONFUSER_CLASSES,
    DRONE,
    format_false_alarms,
    format_table,
    is_confuser,
    score,
    stream_fps,
)

POSITIVE_IOU, NEGATIVE_IOU = 0.5, 0.1
HARVEST_CONF = 0.05


def jittered(boxes: np.ndarray, rng: np.random.Generator, copies: int) -> np.ndarray:
    """`copies` versions of each box [n, 4], centre shifted by up to 0.25 of its size, sides scaled 0.8-1.25."""
    boxes = np.repeat(boxes, copies, axis=0)
    size = boxes[:, 2:] - boxes[:, :2]
    centre = (boxes[:, :2] + boxes[:, 2:]) / 2 + rng.uniform(-0.25, 0.25, size.shape) * size
    size = size * np.exp(rng.uniform(np.log(0.8), np.log(1.25), size.shape))
    return np.concatenate([centre - size / 2, centre + size / 2], axis=1).astype(np.float32)


def harvest(weights: Path, out: Path, every: int, copies: int, cfg: VerifierConfig, seed: int = 0) -> None:
    """Crop clips and labels of the train split's detections and drone boxes -> `out/crops.npz`."""
    detector = Detector.from_weights(weights)
    settings = EvalSettings(img_size=trained_img_size(weights), conf=HARVEST_CONF, classes=(DRONE,))
    videos = load_split(load_dataset_spec(ROOT / DATA), "train", None)
    rng = np.random.default_rng(seed)
    parts: dict[str, list[np.ndarray]] = {"crops": [], "log_sides": [], "labels": [], "scores": [], "video": []}
    for v, video in enumerate(tqdm(videos, unit="video")):
        frames = scored_frames(video, every)
        detections, _ = detect_video(detector, video, frames, settings)
        for frame, det in zip(frames, detections, strict=True):
            truth = video.boxes(frame)[0]
            iou = iou_matrix(det.boxes_xyxy, truth).max(1) if len(truth) else np.zeros(len(det.boxes_xyxy))
            keep = (iou >= POSITIVE_IOU) | (iou < NEGATIVE_IOU)
            boxes = np.concatenate([det.boxes_xyxy[keep], jittered(truth, rng, copies)])
            if not len(boxes):
                continue
            clip = [video.frame(i) for i in clip_indices(frame, cfg.num_frames)]
            parts["crops"].append(crop_windows(clip, boxes, cfg))
            parts["log_sides"].append(box_log_sides(boxes))
            parts["labels"].append(np.concatenate([iou[keep] >= POSITIVE_IOU, np.ones(len(truth) * copies, bool)]))
            parts["scores"].append(np.concatenate([det.scores[keep], np.full(len(truth) * copies, -1.0)]))
            parts["video"].append(np.full(len(boxes), v, np.int32))
    out.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.concatenate(p) for k, p in parts.items()}
    np.savez(out / "crops.npz", **arrays, names=np.array([v.name for v in videos]))
    labels = arrays["labels"]
    print(f"{len(labels)} crops: {int(labels.sum())} drone, {int((~labels).sum())} not "
          f"({int((arrays['scores'] >= 0).sum())} of them detections)")


def augment(crops: torch.Tensor, rng: torch.Generator) -> torch.Tensor:
    """Random horizontal flips and brightness/contrast changes of crop clips Tensor[N, T, 3, S, S]."""
    flip = torch.rand(len(crops), generator=rng) < 0.5
    crops = torch.where(flip[:, None, None, None, None], crops.flip(-1), crops)
    gain = torch.empty(len(crops), 1, 1, 1, 1).uniform_(0.7, 1.3, generator=rng)
    bias = torch.empty(len(crops), 1, 1, 1, 1).uniform_(-0.1, 0.1, generator=rng)
    return (crops * gain + bias).clamp_(0, 1)


def ranking_ap(labels: np.ndarray, scores: np.ndarray) -> float:
    """Average precision of ranking `labels` (bool) by `scores`, highest first."""
    hits = labels[np.argsort(-scores, kind="stable")]
    precision = np.cumsum(hits) / np.arange(1, len(hits) + 1)
    return float(precision[hits].sum() / max(hits.sum(), 1))


def holdout_report(model: ClipVerifier, data: dict[str, np.ndarray], held: np.ndarray) -> None:
    """Print, for the detections of the held-out videos, the AP of ranking them by the fused score
    at several powers of the verifier's probability (0 = the detector alone) and how many
    non-drones stay at 0.25 or above."""
    rows = np.flatnonzero(held & (data["scores"] >= 0))
    probabilities = np.concatenate([
        torch.sigmoid(model.eval()(crops_to_tensor(data["crops"][rows[i:i + 512]]),
                                   torch.from_numpy(data["log_sides"][rows[i:i + 512]]))).detach().numpy()
        for i in range(0, len(rows), 512)])
    labels, scores = data["labels"][rows], data["scores"][rows]
    for power in (0.0, 0.5, 1.0, 2.0, 4.0):
        fused = fuse_scores(scores, probabilities, power)
        print(f"held-out detections ({int(labels.sum())} drone, {int((~labels).sum())} not): power {power:g}: "
              f"AP {ranking_ap(labels, fused):.3f}, non-drones >= 0.25: {int((fused[~labels] >= 0.25).sum())}")


def train(folder: Path, epochs: int, batch: int, cfg: VerifierConfig, holdout: int = 0, name: str = "verifier",
          seed: int = 0) -> None:
    """Fit the verifier on `folder/crops.npz` (class-balanced BCE, AdamW, one-cycle) -> `folder/NAME.safetensors`;
    with `holdout` k > 0, on the videos whose index is not 0 mod k, reporting on the others. A verifier
    of fewer frames than harvested sees the last ones."""
    data = dict(np.load(folder / "crops.npz"))
    data["crops"] = data["crops"][:, -cfg.num_frames:]
    held = data["video"] % holdout == 0 if holdout else np.zeros(len(data["labels"]), bool)
    crops, sides = data["crops"][~held], torch.from_numpy(data["log_sides"][~held])
    labels = torch.from_numpy(data["labels"][~held]).float()
    torch.manual_seed(seed)
    rng = torch.Generator().manual_seed(seed)
    model = ClipVerifier(cfg)
    optimizer = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=5e-4)
    steps = epochs * ((len(labels) + batch - 1) // batch)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, 2e-3, total_steps=steps, pct_start=0.1)
    loss_fn = torch.nn.BCEWithLogitsLoss(pos_weight=(1 - labels).sum() / labels.sum())
    begin = time.perf_counter()
    for epoch in range(epochs):
        model.train()
        order = torch.randperm(len(labels), generator=rng)
        total = 0.0
        for start in tqdm(range(0, len(order), batch), desc=f"epoch {epoch + 1}/{epochs}", leave=False):
            index = order[start:start + batch]
            x = augment(crops_to_tensor(crops[index.numpy()]), rng)
            loss = loss_fn(model(x, sides[index]), labels[index])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
            total += loss.item() * len(index)
        print(f"epoch {epoch + 1}: loss {total / len(labels):.4f}", flush=True)
    minutes = (time.perf_counter() - begin) / 60
    print(f"{len(labels)} crops, {minutes:.1f} minutes")
    if holdout:
        holdout_report(model, data, held)
    save_verifier(model, folder / f"{name}{'-holdout' if holdout else ''}.safetensors",
                  {"train_minutes": f"{minutes:.1f}", "crops": str(len(labels))})


def evaluate_split(folder: Path, weights: Path, every: int, out: Path, name: str, power: float | None,
                   verifier: str = "verifier") -> None:
    """Score the val split with the detector alone and with the verifier in one pass.

    The verified row goes to `out/NAME.json` (the ablation table's rows), the detector's to
    `folder/results/detector.json`, and both rows' detections to `folder/results/*.predictions.json`.
    """
    detector = Detector.from_weights(weights)
    model = load_verifier(folder / f"{verifier}.safetensors")
    if power is not None:
        model.cfg = VerifierConfig(**{**model.cfg.to_dict(), "power": power})
    settings = EvalSettings(img_size=trained_img_size(weights), classes=(DRONE,))
    videos = load_split(load_dataset_spec(ROOT / DATA), "val", None)
    objects = {v.name: v for v in load_split(load_dataset_spec(ROOT / DATA_CONFUSER_CLASSES), "val", None)
               if is_confuser(v.name)}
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
            clip = [video.frame(i) for i in clip_indices(frame, model.cfg.num_frames)]
            begin = time.perf_counter()
            kept = verify(model, clip, det, settings.conf)
            checked.append(FramePredictions(video.name, frame, kept.boxes_xyxy, kept.scores, kept.classes))
            seconds["verifier"] += time.perf_counter() - begin
    budget = {"every": every, "img_size": settings.img_size, "num_frames": detector.cfg.num_frames, "fps": None,
              "verifier": model.cfg.to_dict(), "seconds": seconds}
    rows = {"detector": {**budget, **score(truths, alone, objects)},
            name: {**budget, **score(truths, checked, objects)}}
    results = folder / "results"
    results.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    (results / "detector.json").write_text(json.dumps(rows["detector"], indent=1))
    (out / f"{name}.json").write_text(json.dumps(rows[name], indent=1))
    fps = {v.name: float(v.fps) for v in videos if v.fps}
    write_predictions_file(results / "detector.predictions.json", truths, alone, fps)
    write_predictions_file(results / f"{name}.predictions.json", truths, checked, fps)
    print(format_table(rows))
    print(format_false_alarms(rows))
    print(f"seconds: detector {seconds['detector']:.0f}, verifier {seconds['verifier']:.0f}")


def measure_fps(folder: Path, weights: Path, out: Path, name: str, verifier: str = "verifier") -> None:
    """Single-stream FPS on the first 110 frames of the first visible drone val video at its own
    resolution (the verifier crops the source frames), without and with the verifier, one after the
    other; written into the verified row `out/NAME.json`."""
    video = next(v for v in load_split(load_dataset_spec(ROOT / DATA), "val", None)
                 if Path(v.name).name.upper().startswith("V_DRONE"))
    frames = [video.frame(i) for i in range(min(110, video.num_frames))]
    detector, model = Detector.from_weights(weights), load_verifier(folder / f"{verifier}.safetensors")
    alone = stream_fps(detector, frames, trained_img_size(weights))
    checked = stream_fps(detector, frames, trained_img_size(weights), verifier=model)
    row = json.loads((out / f"{name}.json").read_text())
    row.update({"fps": checked, "fps_detector_alone": alone, "fps_video": video.name})
    (out / f"{name}.json").write_text(json.dumps(row, indent=1))
    print(f"{video.name} ({frames[0].shape[1]}x{frames[0].shape[0]}): detector alone {alone:.1f} frames/s, "
          f"with the verifier {checked:.1f} ({checked / alone:.2f} of it)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    h = sub.add_parser("harvest")
    h.add_argument("--weights", required=True, type=Path)
    h.add_argument("--out", default="runs/verifier", type=Path)
    h.add_argument("--every", type=int, default=15)
    h.add_argument("--copies", type=int, default=2, help="jittered copies of each labelled drone box")
    t = sub.add_parser("train")
    t.add_argument("folder", type=Path)
    t.add_argument("--epochs", type=int, default=10)
    t.add_argument("--frames", type=int, default=5, help="frames per crop clip (at most the harvested 5)")
    t.add_argument("--name", default="verifier", help="file name of the verifier in FOLDER (without .safetensors)")
    t.add_argument("--batch", type=int, default=128)
    t.add_argument("--holdout", type=int, default=0, help="hold out every k-th training video and report on it")
    e = sub.add_parser("evaluate")
    e.add_argument("folder", type=Path)
    e.add_argument("--weights", required=True, type=Path)
    e.add_argument("--every", type=int, default=60)
    e.add_argument("--power", type=float, help="power of the verifier's probability in the fused score "
                   "(default: its config's)")
    e.add_argument("--verifier", default="verifier", help="the verifier's file name in FOLDER (without .safetensors)")
    e.add_argument("--name", help="name of the verified row (default: the weights' folder name + -verified)")
    e.add_argument("--out", type=Path, default=ROOT / "benchmarks/ablation/results", help="row folder")
    f = sub.add_parser("fps")
    f.add_argument("folder", type=Path)
    f.add_argument("--weights", required=True, type=Path)
    f.add_argument("--verifier", default="verifier", help="the verifier's file name in FOLDER (without .safetensors)")
    f.add_argument("--name", help="the verified row (default: the weights' folder name + -verified)")
    f.add_argument("--out", type=Path, default=ROOT / "benchmarks/ablation/results", help="row folder")
    for p in (h, t, e):
        p.add_argument("--threads", type=int, default=2)
    f.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.command == "harvest":
        harvest(args.weights, args.out, args.every, args.copies, VerifierConfig())
    elif args.command == "train":
        train(args.folder, args.epochs, args.batch, VerifierConfig(num_frames=args.frames), args.holdout, args.name)
    elif args.command == "evaluate":
        name = args.name or f"{args.weights.parent.name}-verified"
        evaluate_split(args.folder, args.weights, args.every, args.out, name, args.power, args.verifier)
    else:
        measure_fps(args.folder, args.weights, args.out, args.name or f"{args.weights.parent.name}-verified",
                    args.verifier)


if __name__ == "__main__":
    main()
