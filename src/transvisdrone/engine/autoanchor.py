"""Anchor fitness and the k-means refit (YOLOv5's autoanchor), for datasets of tiny drones."""

from __future__ import annotations

import numpy as np
from scipy.cluster.vq import kmeans

from ..data.video import Video


def label_sizes(videos: list[Video], img_size: int) -> np.ndarray:
    """Array[N, 2] (w, h) of every labelled box, in pixels of the letterboxed `img_size` input."""
    sizes = []
    for video in videos:
        scale = img_size / max(video.frame_size)
        for boxes in video.labels.boxes.values():
            if len(boxes):
                sizes.append((boxes[:, 2:4] - boxes[:, 0:2]) * scale)
    return np.concatenate(sizes).astype(np.float64) if sizes else np.zeros((0, 2))


def best_possible_recall(sizes: np.ndarray, anchors: np.ndarray, threshold: float = 4.0) -> float:
    """Share of boxes whose best anchor is within `threshold` in both w and h ratio; anchors Array[K, 2]."""
    if len(sizes) == 0:
        return 1.0
    ratio = sizes[:, None] / anchors[None]
    best = np.minimum(ratio, 1 / ratio).min(2).max(1)
    return float((best > 1 / threshold).mean())


def _fitness(anchors: np.ndarray, sizes: np.ndarray, threshold: float) -> float:
    ratio = sizes[:, None] / anchors[None]
    best = np.minimum(ratio, 1 / ratio).min(2).max(1)
    return float((best * (best > 1 / threshold)).mean())


def kmeans_anchors(sizes: np.ndarray, count: int, threshold: float = 4.0, generations: int = 1000,
                   seed: int = 0) -> np.ndarray:
    """`count` anchors (Array[count, 2], ascending area) from k-means on box sizes, refined by mutation.

    As YOLOv5: boxes under 2 px are ignored, k-means runs on whitened sizes, then a simple
    evolution keeps mutations that raise the mean best-ratio fitness.
    """
    rng = np.random.default_rng(seed)
    sizes = sizes[(sizes >= 2.0).any(1)]
    if len(sizes) < count:
        raise ValueError(f"{len(sizes)} boxes are too few to fit {count} anchors")
    std = sizes.std(0).clip(min=1e-6)
    centres, _ = kmeans(sizes / std, count, iter=30, seed=int(rng.integers(1 << 31)))
    anchors = centres * std
    if len(anchors) < count:  # k-means merged clusters: fill with jittered copies
        anchors = np.concatenate([anchors, anchors[rng.integers(0, len(anchors), count - len(anchors))] * 1.1])
    best = _fitness(anchors, sizes, threshold)
    for _ in range(generations):
        mutation = np.where(rng.random(anchors.shape) < 0.9, rng.standard_normal(anchors.shape) * 0.1 + 1, 1)
        candidate = (anchors * mutation.clip(0.3, 3.0)).clip(min=2.0)
        score = _fitness(candidate, sizes, threshold)
        if score > best:
            anchors, best = candidate, score
    return anchors[np.argsort(anchors.prod(1))]


def refit_if_needed(sizes: np.ndarray, anchors: list[list[float]], threshold: float = 4.0,
                    min_recall: float = 0.98, seed: int = 0) -> tuple[list[list[float]], float, float]:
    """Refit anchors when best possible recall is below `min_recall` and the refit is better.

    Returns:
        (anchors per level as flat (w, h) lists, recall before, recall after).
    """
    current = np.array(anchors, dtype=np.float64).reshape(-1, 2)
    before = best_possible_recall(sizes, current, threshold)
    if before >= min_recall or len(sizes) < len(current):
        return anchors, before, before
    fitted = kmeans_anchors(sizes, len(current), threshold, seed=seed)
    after = best_possible_recall(sizes, fitted, threshold)
    if after <= before:
        return anchors, before, before
    per_level = len(anchors[0]) // 2
    levels = [fitted[i * per_level:(i + 1) * per_level].round(2).flatten().tolist() for i in range(len(anchors))]
    return levels, before, after
