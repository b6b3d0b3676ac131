"""Training a verifier (`models.verifier.ClipVerifier`) on a detector's own detections.

`harvest_crops` runs the detector on every `every`-th labelled frame of a split and keeps a crop
clip of each detection that is clearly a drone (IoU >= 0.5 with a labelled box) or clearly not
(best IoU < 0.1; the ones between are left out), and of every labelled box, shifted and resized at
random as a detector's box would be (`jittered`). `fit_verifier` fits the verifier on them with
class-balanced BCE, AdamW and a one-cycle schedule, flips and brightness changes as augmentation
(optionally thermal polarity inversion and gamma, for other sensors).
Crop sets are `.npz` files of plain arrays (`save_crops`, `load_crops`; no pickle).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ..api import Detector
from ..data.clips import clip_indices
from ..data.video import Video
from ..errors import DataError
from ..inference.verify import at_source_size, box_log_sides, crop_windows, crops_to_tensor
from ..metrics.match import pairwise_iou
from ..models.verifier import ClipVerifier, VerifierConfig
from ..npz_file import read_npz
from ..weights.format import atomic_write
from .evaluation import detect_video, eval_settings, scored_frames

POSITIVE_IOU, NEGATIVE_IOU = 0.5, 0.1


@dataclass
class CropSet:
    """Crop clips with labels.

    Attributes:
        crops: Array[N, T, S, S, 3] uint8 BGR.
        log_sides: Array[N] float32, `inference.verify.box_log_sides` of each box.
        labels: Array[N] bool, drone or not.
        scores: Array[N] float32 detector score, -1 for a jittered labelled box.
        video: Array[N] int32 index into `names`.
        names: Array[V] str, the videos' names.
    """

    crops: np.ndarray
    log_sides: np.ndarray
    labels: np.ndarray
    scores: np.ndarray
    video: np.ndarray
    names: np.ndarray

    def subset(self, keep: np.ndarray) -> CropSet:
        """The crops where `keep` (Array[N] bool) holds."""
        return CropSet(self.crops[keep], self.log_sides[keep], self.labels[keep], self.scores[keep],
                       self.video[keep], self.names)


def jittered(boxes: np.ndarray, rng: np.random.Generator, copies: int) -> np.ndarray:
    """Array[n * copies, 4]: each box shifted by up to a quarter of its size and its sides scaled by 0.8-1.25."""
    boxes = np.repeat(np.asarray(boxes, np.float32).reshape(-1, 4), copies, axis=0)
    size = boxes[:, 2:] - boxes[:, :2]
    centre = (boxes[:, :2] + boxes[:, 2:]) / 2 + rng.uniform(-0.25, 0.25, size.shape) * size
    size = size * np.exp(rng.uniform(np.log(0.8), np.log(1.25), size.shape))
    return np.concatenate([centre - size / 2, centre + size / 2], axis=1).astype(np.float32)


def harvest_video(detector: Detector, video: Video, index: int, cfg: VerifierConfig, every: int = 15,
                  copies: int = 2, conf: float = 0.05, img_size: int | None = 640,
                  classes: tuple[int, ...] | None = None, seed: int = 0,
                  on_scored: Callable[[int], None] | None = None) -> CropSet:
    """The crop clips of one video (see `harvest_crops`): its `video` indices all 0, `names` its name alone.

    Args:
        index: The video's place in its split: with `seed`, it seeds the video's jitter, so a video's crops
            do not depend on the videos harvested before it (or on the process harvesting it).
        on_scored: Called with the number of frames just scored (progress).
    """
    alone = Detector(detector.model, detector.device)
    settings = eval_settings(img_size=img_size, conf=conf, classes=classes)
    rng = np.random.default_rng([seed, index])
    frames = scored_frames(video, every)
    parts: dict[str, list[np.ndarray]] = {f.name: [] for f in fields(CropSet) if f.name != "names"}
    detections, _ = detect_video(alone, video, frames, settings, on_scored)
    for frame, det in zip(frames, detections, strict=True):
        truth = video.boxes(frame)[0]
        iou = pairwise_iou(det.boxes_xyxy, truth).max(1) if len(truth) else np.zeros(len(det.boxes_xyxy))
        keep = (iou >= POSITIVE_IOU) | (iou < NEGATIVE_IOU)
        boxes = np.concatenate([det.boxes_xyxy[keep], jittered(truth, rng, copies)])
        if not len(boxes):
            continue
        clip = [at_source_size(video.frame(i), video.frame_size) for i in clip_indices(frame, cfg.num_frames)]
        parts["crops"].append(crop_windows(clip, boxes, cfg))
        parts["log_sides"].append(box_log_sides(boxes))
        parts["labels"].append(np.concatenate([iou[keep] >= POSITIVE_IOU, np.ones(len(truth) * copies, bool)]))
        parts["scores"].append(np.concatenate([det.scores[keep], np.full(len(truth) * copies, -1.0)])
                               .astype(np.float32))
        parts["video"].append(np.zeros(len(boxes), np.int32))
    video.reader.release()
    empty = {"crops": np.zeros((0, cfg.num_frames, cfg.size, cfg.size, 3), np.uint8),
             "log_sides": np.zeros(0, np.float32), "labels": np.zeros(0, bool), "scores": np.zeros(0, np.float32),
             "video": np.zeros(0, np.int32)}
    return CropSet(**{k: np.concatenate(p) if p else empty[k] for k, p in parts.items()},
                   names=np.array([video.name]))


def concat_crops(sets: Sequence[CropSet]) -> CropSet:
    """One crop set of per-video sets (`harvest_video`), in order: `video` indexes the videos of `sets`.

    Raises:
        DataError: No crop clip in any of them.
    """
    if not sum(len(s.labels) for s in sets):
        raise DataError("no detection and no labelled box on the scored frames: nothing to train a verifier on")
    arrays = {f.name: np.concatenate([getattr(s, f.name) for s in sets]) for f in fields(CropSet)
              if f.name not in ("video", "names")}
    video = np.concatenate([np.full(len(s.labels), v, np.int32) for v, s in enumerate(sets)])
    return CropSet(**arrays, video=video, names=np.array([str(s.names[0]) for s in sets]))


def harvest_crops(detector: Detector, videos: Sequence[Video], cfg: VerifierConfig, every: int = 15,
                  copies: int = 2, conf: float = 0.05, img_size: int | None = 640,
                  classes: tuple[int, ...] | None = None, seed: int = 0, progress: bool = True) -> CropSet:
    """Crop clips of `detector`'s detections (labelled by IoU) and of the labelled boxes of `videos`.

    Args:
        detector: Run alone (its own verifier, if any, is not used).
        videos: A labelled split; frames of a shrunk cache are resized back to the source size.
        cfg: The verifier's crop geometry and clip length.
        every: Score every k-th labelled frame of interest.
        copies: Jittered copies of each labelled box.
        conf: Keep detections scoring at least this.
        img_size: The detector's input size (None: each video at its own size).
        classes: Keep detections of these classes only (None: all).
        seed: Of the jitter (each video's drawn from it and the video's index).
        progress: Show a progress bar over the scored frames.
    """
    bar = tqdm(total=sum(len(scored_frames(video, every)) for video in videos), unit="frame", disable=not progress)
    sets = []
    with bar:
        for v, video in enumerate(videos):
            bar.set_description(f"video {v + 1}/{len(videos)} {video.name}")
            sets.append(harvest_video(detector, video, v, cfg, every, copies, conf, img_size, classes, seed,
                                      bar.update))
    return concat_crops(sets)


def save_crops(path: str | Path, crops: CropSet) -> None:
    """Write a crop set as an `.npz` file of its arrays, atomically."""
    def write(tmp: str) -> None:
        with open(tmp, "wb") as file:
            np.savez(file, **{f.name: getattr(crops, f.name) for f in fields(CropSet)})

    atomic_write(path, write)


def load_crops(path: str | Path) -> CropSet:
    """Read a crop set written by `save_crops` (plain arrays only; no pickle).

    Raises:
        DataError: Missing file, or an `.npz` that is not a crop set.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such crop set (write one with `transvisdrone verifier harvest`)")
    arrays = read_npz(path, [f.name for f in fields(CropSet)], "crop set written by `transvisdrone verifier harvest`")
    crops, names, video = arrays["crops"], arrays["names"], arrays["video"]
    consistent = (crops.ndim == 5 and crops.dtype == np.uint8 and crops.shape[-1] == 3
                  and crops.shape[2] == crops.shape[3] and 8 <= crops.shape[2] <= 512
                  and names.ndim == 1 and names.dtype.kind == "U"
                  and all(arrays[k].shape == crops.shape[:1] for k in ("log_sides", "labels", "scores", "video"))
                  and arrays["labels"].dtype == bool and video.dtype.kind in "iu"
                  and (video.size == 0 or 0 <= video.min() <= video.max() < len(names)))
    if not consistent:
        raise DataError(f"{path}: not a crop set written by `transvisdrone verifier harvest` (its arrays' shapes, "
                        f"dtypes or video indices do not fit together, or its crops are not square, 8-512 px)")
    return CropSet(**arrays)


def augment(crops: torch.Tensor, rng: torch.Generator, invert: float = 0.0, gamma: float = 0.0) -> torch.Tensor:
    """Random horizontal flips and brightness/contrast changes of crop clips Tensor[N, T, 3, S, S] in
    [0, 1]; with `invert` > 0 that share of the grey clips (all channels equal: thermal) is inverted
    (the other polarity), with `gamma` > 0 every clip goes through x -> x ** g, log2 g uniform in
    +-gamma (another sensor's tone curve). Each option draws random numbers only when enabled."""
    flip = torch.rand(len(crops), generator=rng) < 0.5
    crops = torch.where(flip[:, None, None, None, None], crops.flip(-1), crops)
    if invert:
        grey = (crops[:, :, :1] == crops).flatten(1).all(1)
        flipped = grey & (torch.rand(len(crops), generator=rng) < invert)
        crops = torch.where(flipped[:, None, None, None, None], 1.0 - crops, crops)
    if gamma:
        exponent = 2.0 ** torch.empty(len(crops), 1, 1, 1, 1).uniform_(-gamma, gamma, generator=rng)
        crops = crops.clamp(0, 1) ** exponent
    gain = torch.empty(len(crops), 1, 1, 1, 1).uniform_(0.7, 1.3, generator=rng)
    bias = torch.empty(len(crops), 1, 1, 1, 1).uniform_(-0.1, 0.1, generator=rng)
    return (crops * gain + bias).clamp_(0, 1)


def fit_verifier(crops: CropSet, cfg: VerifierConfig, epochs: int = 10, batch: int = 128, lr: float = 2e-3,
                 seed: int = 0, progress: bool = True, invert: float = 0.0, gamma: float = 0.0) -> ClipVerifier:
    """A verifier fitted on `crops` (a clip of fewer frames than harvested sees the last ones);
    `invert` and `gamma` are `augment`'s sensor options.

    Raises:
        DataError: The crops hold no drone or no non-drone, or fewer frames than `cfg.num_frames`.
    """
    positives = int(crops.labels.sum())
    if positives == 0 or positives == len(crops.labels):
        raise DataError(f"the crop set needs drones and non-drones; it has {positives} of {len(crops.labels)} drones")
    if crops.crops.shape[1] < cfg.num_frames:
        raise DataError(f"the crops hold {crops.crops.shape[1]} frames, fewer than the verifier's {cfg.num_frames}")
    images = crops.crops[:, -cfg.num_frames:]
    sides, labels = torch.from_numpy(crops.log_sides), torch.from_numpy(crops.labels).float()
    torch.manual_seed(seed)
    rng = torch.Generator().manual_seed(seed)
    model = ClipVerifier(cfg)
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=5e-4)
    steps = epochs * ((len(labels) + batch - 1) // batch)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, lr, total_steps=steps, pct_start=0.1)
    loss_fn = torch.nn.BCEWithLogitsLoss(pos_weight=(1 - labels).sum() / labels.sum())
    model.train()
    bar = tqdm(total=steps, unit="step", disable=not progress)
    with bar:
        for epoch in range(epochs):
            order = torch.randperm(len(labels), generator=rng)
            total = 0.0
            for start in range(0, len(order), batch):
                index = order[start:start + batch]
                x = augment(crops_to_tensor(images[index.numpy()]), rng, invert, gamma)
                loss = loss_fn(model(x, sides[index]), labels[index])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                schedule.step()
                total += loss.item() * len(index)
                bar.update(1)
            bar.set_description(f"epoch {epoch + 1}/{epochs} loss {total / len(labels):.4f}")
    return model.eval()


@torch.inference_mode()
def crop_probabilities(model: ClipVerifier, crops: CropSet, batch: int = 512) -> np.ndarray:
    """Array[N] float32: the verifier's drone probability of every crop clip."""
    images = crops.crops[:, -model.cfg.num_frames:]
    return np.concatenate([torch.sigmoid(model.eval()(crops_to_tensor(images[i:i + batch]),
                                                      torch.from_numpy(crops.log_sides[i:i + batch]))).numpy()
                           for i in range(0, len(images), batch)] or [np.zeros(0, np.float32)])
