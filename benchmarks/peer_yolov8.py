"""Single-frame peer of the ablation benchmark: Ultralytics YOLOv8n trained from scratch on our training
frames and scored by our own metrics.

The peer sees what our models see: the frames of the train split at the resolution of the decoded-frame cache
(longer side 320 by default), every K-th labelled frame, confuser videos included as negatives (frames with an
empty label file). It is scored like `transvisdrone val`: on the labelled frames with `frame % every == 0`,
boxes in the labels' (source) pixels, by `transvisdrone.metrics.evaluate.evaluate`; its predictions file can be
re-scored with `transvisdrone val --predictions FILE`.

Ultralytics is AGPL-3.0 and a test-only dependency (requirements/test-nodeps.txt): only this script imports
it, never the package under src/. It runs with YOLO_OFFLINE=1 and builds the model from `yolov8n.yaml`
(random initialisation), so nothing is downloaded.

How Ultralytics (8.4) trains for a time budget (`time=`): the first epoch is planned with `--epochs`, after it
the epoch count is re-estimated to fit the budget (and re-estimated after every epoch). With few epochs in the
budget, mosaic is switched off after the first epoch (`close_mosaic=10` counts from the re-estimated end), the
learning-rate warm-up spans min(3, epochs - 1) epochs, and the model is validated (on `val`) after the last
epoch and again on best.pt although val=False. `--set KEY=VALUE` passes any other train argument.

Usage:
    python benchmarks/peer_yolov8.py export --data configs/svanstrom.yaml --out runs/peer/data --every 3
    python benchmarks/peer_yolov8.py train --dataset runs/peer/data/data.yaml --minutes 60 --out runs/peer/train
    python benchmarks/peer_yolov8.py predict --weights runs/peer/train/weights/last.pt \\
        --data configs/svanstrom.yaml --split val --every 30 --out runs/peer/preds.json
"""

from __future__ import annotations

import os

os.environ["YOLO_OFFLINE"] = "1"  # before Ultralytics is imported: it must never try to reach the network

import argparse  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import ultralytics.data.utils  # noqa: E402
import ultralytics.utils.torch_utils  # noqa: E402
import yaml  # noqa: E402
from ultralytics import YOLO  # noqa: E402

from transvisdrone.data.config import default_cache_dir  # noqa: E402
from transvisdrone.data.dataset_yaml import load_dataset_spec  # noqa: E402
from transvisdrone.data.sources import load_split  # noqa: E402
from transvisdrone.data.video import Video  # noqa: E402
from transvisdrone.engine.evaluation import scored_frames  # noqa: E402
from transvisdrone.metrics.frames import FramePredictions, FrameTruth  # noqa: E402
from transvisdrone.metrics.predictions_file import write_predictions_file  # noqa: E402
from transvisdrone.metrics.report import build_report, format_table  # noqa: E402

# Ultralytics' dataset check looks for Arial.ttf and, when matplotlib does not know it, asks the network for it
# (YOLO_OFFLINE does not stop that request). The font only serves plots, which are off here.
ultralytics.data.utils.check_font = lambda *args, **kwargs: None

VAL_IMAGES = 64  # images of the `val` list: Ultralytics validates on the last epoch even with val=False


def set_threads(threads: int) -> None:
    """Use `threads` torch threads, also where Ultralytics resets them (its `select_device` sets its own
    NUM_THREADS, min(8, cores - 1), on every CPU train, val and predict call)."""
    torch.set_num_threads(threads)
    ultralytics.utils.torch_utils.NUM_THREADS = threads


def open_split(data: str, split: str, cache_dir: str, cache_max_side: int) -> list[Video]:
    """The videos of `split` of the data YAML, frames from the decoded-frame cache shrunk to `cache_max_side`."""
    return load_split(load_dataset_spec(data), split, cache_dir, cache_max_side=cache_max_side)


def stored_scale(video: Video) -> float:
    """Stored (cached) pixels per source pixel: the factor from the labels' space to `video.frame()`'s."""
    stored_w = getattr(video.reader, "stored_size", video.frame_size)[1]
    return stored_w / video.frame_size[1]


# ---------------------------------------------------------------------------------------------------- export


def yolo_label_lines(boxes_xyxy: np.ndarray, classes: np.ndarray, scale: float, size: tuple[int, int]) -> list[str]:
    """Boxes in source pixels as Ultralytics label lines `cls cx cy w h`, normalised to the stored frame.

    Args:
        boxes_xyxy: Array[n, 4] corners in source pixels.
        classes: Array[n] class indices.
        scale: Stored pixels per source pixel.
        size: (height, width) of the stored frame.
    """
    h, w = size
    boxes = np.asarray(boxes_xyxy, np.float64).reshape(-1, 4) * scale
    boxes = np.clip(boxes, 0.0, [w, h, w, h])
    lines = []
    for (x1, y1, x2, y2), cls in zip(boxes, classes, strict=True):
        if x2 <= x1 or y2 <= y1:
            continue  # nothing left inside the frame
        lines.append(f"{int(cls)} {(x1 + x2) / 2 / w:.6f} {(y1 + y2) / 2 / h:.6f} {(x2 - x1) / w:.6f} "
                     f"{(y2 - y1) / h:.6f}")
    return lines


def image_stem(video: Video, frame: int) -> str:
    """A file name stem unique in the dataset: the video name with path separators flattened, and the frame."""
    return f"{re.sub(r'[^A-Za-z0-9_.-]', '_', video.name)}_f{frame:06d}"


def clear_export(out: Path) -> None:
    """Remove what an earlier export wrote under `out` (only the files and folders this script writes)."""
    for folder in (out / "images" / "train", out / "labels" / "train"):
        shutil.rmtree(folder, ignore_errors=True)
    for file in (out / "labels" / "train.cache", out / "val.txt", out / "data.yaml"):
        file.unlink(missing_ok=True)


def export_video(video: Video, frames: Sequence[int], images: Path, labels: Path) -> tuple[int, int]:
    """Write `frames` of `video` as JPEG images with their label files.

    Returns:
        (frames with at least one box, boxes written).
    """
    scale = stored_scale(video)
    positives = boxes_written = 0
    for frame in frames:
        image = video.frame(frame)
        lines = yolo_label_lines(*video.boxes(frame), scale, image.shape[:2])
        stem = image_stem(video, frame)
        if not cv2.imwrite(str(images / f"{stem}.jpg"), image):
            raise OSError(f"cannot write {images / f'{stem}.jpg'}")
        (labels / f"{stem}.txt").write_text("".join(line + "\n" for line in lines))
        positives += bool(lines)
        boxes_written += len(lines)
    return positives, boxes_written


def write_data_yaml(out: Path, names: Sequence[str], val_images: int) -> Path:
    """data.yaml of the exported dataset. `val` lists an evenly spaced subset of the train images: training
    runs with val=False, but Ultralytics still validates after the last epoch and on the final weights."""
    images = sorted((out / "images" / "train").glob("*.jpg"))
    step = max(1, len(images) // max(1, val_images))
    (out / "val.txt").write_text("".join(f"./images/train/{p.name}\n" for p in images[::step][:val_images]))
    data = {"path": str(out.resolve()), "train": "images/train", "val": "val.txt",
            "names": dict(enumerate(names))}
    path = out / "data.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def export(args: argparse.Namespace) -> None:
    """`export`: the train split as an Ultralytics YOLO-format dataset, every K-th labelled frame."""
    if args.every < 1:
        raise SystemExit(f"--every must be >= 1, got {args.every}")
    spec = load_dataset_spec(args.data)
    videos = load_split(spec, args.split, args.cache_dir, cache_max_side=args.cache_max_side)
    out = Path(args.out)
    clear_export(out)
    images, labels = out / "images" / "train", out / "labels" / "train"
    images.mkdir(parents=True)
    labels.mkdir(parents=True)
    counts = {"videos": len(videos), "negative_videos": 0, "images": 0, "positive_images": 0, "boxes": 0}
    start = time.perf_counter()
    for video in videos:
        every = args.every if video.labels.num_boxes else (args.every_negative or args.every)
        frames = scored_frames(video, every)
        positives, boxes = export_video(video, frames, images, labels)
        counts["images"] += len(frames)
        counts["positive_images"] += positives
        counts["boxes"] += boxes
        counts["negative_videos"] += positives == 0
    counts["negative_images"] = counts["images"] - counts["positive_images"]
    data_yaml = write_data_yaml(out, spec.names, args.val_images)
    print(json.dumps(counts))
    print(f"wrote {counts['images']} images ({counts['positive_images']} with a target, "
          f"{counts['negative_images']} without; {counts['boxes']} boxes) from {counts['videos']} videos "
          f"({counts['negative_videos']} without any target) in {time.perf_counter() - start:.1f} s; "
          f"dataset: {data_yaml}")


# ----------------------------------------------------------------------------------------------------- train


class ThroughputMeter:
    """Training images per second, from Ultralytics callbacks; counts only the batches of the epochs (not the
    validation or checkpointing between them)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.images = 0
        self._epoch_batches = 0
        self._epoch_start = 0.0
        self._last_batch_end = 0.0

    def attach(self, model: YOLO) -> None:
        model.add_callback("on_train_epoch_start", self.on_epoch_start)
        model.add_callback("on_train_batch_end", self.on_batch_end)
        model.add_callback("on_train_epoch_end", self.on_epoch_end)

    def on_epoch_start(self, trainer: object) -> None:
        self._epoch_batches = 0
        self._epoch_start = self._last_batch_end = time.perf_counter()

    def on_batch_end(self, trainer: object) -> None:
        self._epoch_batches += 1
        self._last_batch_end = time.perf_counter()

    def on_epoch_end(self, trainer: object) -> None:
        """Add the epoch's images (the last batch of an epoch is short; a timed stop can end one early)."""
        self.images += min(self._epoch_batches * trainer.batch_size, len(trainer.train_loader.dataset))
        self.seconds += self._last_batch_end - self._epoch_start

    @property
    def images_per_second(self) -> float:
        return self.images / self.seconds if self.seconds > 0 else 0.0


def parse_overrides(pairs: Sequence[str]) -> dict[str, object]:
    """`KEY=VALUE` strings as Ultralytics train arguments, each VALUE read as YAML (`0.5`, `AdamW`, `false`)."""
    overrides = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set expects KEY=VALUE, got {pair!r}")
        overrides[key] = yaml.safe_load(value)
    return overrides


def train(args: argparse.Namespace) -> None:
    """`train`: the peer from scratch, for a wall-clock budget of `--minutes` or for `--epochs` epochs."""
    set_threads(args.threads)
    out = Path(args.out).resolve()
    model = YOLO(f"{args.model}.yaml")  # architecture only, random weights: nothing to download
    meter = ThroughputMeter()
    meter.attach(model)
    start = time.perf_counter()
    settings = dict(data=str(Path(args.dataset).resolve()), imgsz=args.img, batch=args.batch, epochs=args.epochs,
                    device=args.device, workers=args.workers, val=False, plots=False,
                    pretrained=False, amp=False, seed=args.seed, project=str(out.parent), name=out.name,
                    exist_ok=True)
    if args.minutes is not None:
        settings["time"] = args.minutes / 60
    settings.update(parse_overrides(args.set))
    model.train(**settings)
    weights = out / "weights"
    print(f"trained {time.perf_counter() - start:.0f} s in all; {meter.images} images in {meter.seconds:.0f} s of "
          f"training batches: {meter.images_per_second:.2f} images/s at {args.img} px, batch {args.batch}, "
          f"{args.threads} thread(s)")
    for name in ("best.pt", "last.pt"):
        path = weights / name
        print(f"{name}: {path if path.is_file() else 'not written'}")


# --------------------------------------------------------------------------------------------------- predict


def predict_videos(weights: str, videos: Sequence[Video], frames_by_video: dict[str, list[int]],
                   img_size: int = 320, conf: float = 0.001, iou: float = 0.6, batch: int = 16,
                   device: str = "cpu") -> tuple[list[FramePredictions], float]:
    """Run the Ultralytics checkpoint on the given frames, one frame at a time (no temporal context).

    Frames are read from each video's reader (the shrunk cache), detections are mapped back to source pixels,
    the labels' space. The checkpoint is loaded with pickle (Ultralytics' .pt format): acceptable here because
    it is a file this benchmark wrote itself with `train`; do not point it at checkpoints from elsewhere.

    Args:
        weights: Ultralytics .pt checkpoint.
        videos: The videos.
        frames_by_video: Video name -> frames to detect on; videos not in it are skipped.
        img_size: Network input size (longer side), as in training.
        conf: Score threshold before NMS.
        iou: NMS IoU threshold.
        batch: Frames per forward pass.
        device: Torch device.

    Returns:
        (one `FramePredictions` per requested frame, seconds spent in Ultralytics' predict calls:
        preprocessing, forward pass and NMS, after one warm-up call; reading frames is not counted).
    """
    model = YOLO(weights)
    options = {"imgsz": img_size, "conf": conf, "iou": iou, "device": device, "max_det": 300, "verbose": False}
    warmed_up = False
    seconds = 0.0
    predictions: list[FramePredictions] = []
    for video in videos:
        frames = frames_by_video.get(video.name, [])
        to_source = 1.0 / stored_scale(video)
        for start in range(0, len(frames), batch):
            chunk = frames[start:start + batch]
            images = [video.frame(f) for f in chunk]  # BGR, as Ultralytics expects of arrays
            if not warmed_up:
                model.predict(images[:1], **options)
                warmed_up = True
            begin = time.perf_counter()
            results = model.predict(images, **options)
            seconds += time.perf_counter() - begin
            for frame, result in zip(chunk, results, strict=True):
                boxes = result.boxes
                predictions.append(FramePredictions(video.name, frame, boxes.xyxy.cpu().numpy() * to_source,
                                                    boxes.conf.cpu().numpy(), boxes.cls.cpu().numpy().astype(int)))
    return predictions, seconds


def truths_of(videos: Sequence[Video], frames_by_video: dict[str, list[int]]) -> list[FrameTruth]:
    """The ground truth of the scored frames, as `transvisdrone.engine.evaluation` builds it."""
    return [FrameTruth(video.name, frame, *video.boxes(frame))
            for video in videos for frame in frames_by_video.get(video.name, [])]


def predict(args: argparse.Namespace) -> None:
    """`predict`: detections on the labelled frames with `frame % every == 0`, written and scored."""
    if args.every < 1:
        raise SystemExit(f"--every must be >= 1, got {args.every}")
    set_threads(args.threads)
    videos = open_split(args.data, args.split, args.cache_dir, args.cache_max_side)
    frames_by_video = {video.name: scored_frames(video, args.every) for video in videos}
    truths = truths_of(videos, frames_by_video)
    if not truths:
        raise SystemExit(f"no labelled frame with frame % {args.every} == 0 in split {args.split!r}")
    predictions, seconds = predict_videos(args.weights, videos, frames_by_video, args.img, args.conf, args.iou,
                                          args.batch, args.device)
    fps = {v.name: float(v.fps) for v in videos if v.fps and v.fps > 0}
    path = write_predictions_file(args.out, truths, predictions, fps)
    metrics, report = build_report(truths, predictions, fps)
    report.update(fps=len(truths) / seconds if seconds > 0 else 0.0,
                  fps_processed=len(truths) / seconds if seconds > 0 else 0.0, seconds=seconds)
    if args.metrics_out:
        Path(args.metrics_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.metrics_out).write_text(json.dumps(report, indent=2))
    print(format_table(report))
    print(f"predictions: {path} ({len(videos)} videos; re-score with `transvisdrone val --predictions {path}`);"
          f" inference {seconds:.1f} s for {len(truths)} frames at {args.img} px, {args.threads} thread(s)")


# ------------------------------------------------------------------------------------------------------- CLI


def add_data_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", default="configs/svanstrom.yaml", help="our data YAML (default %(default)s)")
    parser.add_argument("--cache-dir", default=default_cache_dir(), help="decoded-frame cache folder")
    parser.add_argument("--cache-max-side", type=int, default=320,
                        help="longer side of the cached frames (default %(default)s, as our training uses)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("export", help="write the train split as an Ultralytics YOLO-format dataset",
                       description=export.__doc__)
    add_data_arguments(p)
    p.add_argument("--split", default="train", help="split to export (default %(default)s)")
    p.add_argument("--every", type=int, default=3,
                   help="keep the labelled frames with frame %% K == 0 (default %(default)s)")
    p.add_argument("--every-negative", type=int,
                   help="K for the videos without any target (default: --every)")
    p.add_argument("--val-images", type=int, default=VAL_IMAGES,
                   help="train images listed as `val` for Ultralytics' end-of-training check (default %(default)s)")
    p.add_argument("--out", default="runs/peer/data", help="dataset folder (default %(default)s)")
    p.set_defaults(func=export)

    p = sub.add_parser("train", help="train YOLOv8n from scratch for a wall-clock budget", description=train.__doc__)
    p.add_argument("--dataset", default="runs/peer/data/data.yaml", help="data.yaml written by export")
    p.add_argument("--model", default="yolov8n", choices=["yolov8n", "yolo11n"],
                   help="Ultralytics architecture, randomly initialised (default %(default)s)")
    p.add_argument("--minutes", type=float,
                   help="wall-clock training budget in minutes (default: none, train --epochs epochs)")
    p.add_argument("--epochs", type=int, default=100,
                   help="epochs, or with --minutes the cap that Ultralytics re-plans to fit the budget after the first "
                        "epoch (default %(default)s, Ultralytics' own); optimizer=auto chooses from it (MuSGD above "
                        "10k iterations of 64 images, else AdamW). A fixed epoch count makes the result independent of "
                        "what else runs on the machine")
    p.add_argument("--img", type=int, default=320, help="training image size (default %(default)s)")
    p.add_argument("--batch", type=int, default=16, help="batch size (default %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default %(default)s)")
    p.add_argument("--workers", type=int, default=1,
                   help="dataloader workers (default %(default)s; Ultralytics uses 0 on the CPU whatever is set)")
    p.add_argument("--device", default="cpu", help="torch device (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="Ultralytics training seed (default %(default)s)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="any other Ultralytics train argument, repeatable (e.g. --set warmup_epochs=0.5)")
    p.add_argument("--out", default="runs/peer/train", help="run folder; weights in OUT/weights")
    p.set_defaults(func=train)

    p = sub.add_parser("predict", help="detect on a split's scored frames and print our metrics",
                       description=predict.__doc__)
    p.add_argument("--weights", required=True, help="Ultralytics .pt written by train (loaded with pickle)")
    add_data_arguments(p)
    p.add_argument("--split", default="val", help="split to score (default %(default)s)")
    p.add_argument("--every", type=int, default=30,
                   help="score the labelled frames with frame %% K == 0 (default %(default)s)")
    p.add_argument("--img", type=int, default=320, help="network input size (default %(default)s)")
    p.add_argument("--conf", type=float, default=0.001, help="score threshold before NMS (default %(default)s)")
    p.add_argument("--iou", type=float, default=0.6, help="NMS IoU threshold (default %(default)s)")
    p.add_argument("--batch", type=int, default=16, help="frames per forward pass (default %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default %(default)s)")
    p.add_argument("--device", default="cpu", help="torch device (default %(default)s)")
    p.add_argument("--out", default="runs/peer/preds.json", help="predictions file (default %(default)s)")
    p.add_argument("--metrics-out", help="also write the metrics report as JSON here")
    p.set_defaults(func=predict)
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()
