"""The paper's encounter rate for datasets without target range (NPS, FL-Drones): the share of
targets detected continuously for at least 3 s (paper §5.3, "Encounter Detection Rate")."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import DataError
from .frames import FramePredictions, FrameTruth, pair_frames
from .match import match_frame

__all__ = ["EncounterRate", "TargetEncounter", "encounter_rate"]


@dataclass(frozen=True)
class TargetEncounter:
    """One target of one video.

    Attributes:
        video: Video name.
        target_id: Target identity within the video.
        scored_frames: Scored frames showing the target.
        longest_run_frames: Span in video frames (last - first + 1) of its longest detected run.
        longest_run_seconds: That span divided by the video's fps.
        detected: Whether the longest run spans >= `min_seconds` * fps frames.
    """

    video: str
    target_id: int
    scored_frames: int
    longest_run_frames: int
    longest_run_seconds: float
    detected: bool


@dataclass(frozen=True)
class EncounterRate:
    """Per-target results and the rate `detected / targets` (None without targets)."""

    targets: list[TargetEncounter]
    detected: int
    rate: float | None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {"targets": [asdict(t) for t in self.targets], "detected": self.detected,
                "total": len(self.targets), "rate": self.rate}


def _target_ids(truth: FrameTruth) -> np.ndarray:
    """Array[G] target identities of a frame; a lone unnamed target is target 0."""
    if truth.target_ids is not None:
        if len(np.unique(truth.target_ids)) < len(truth.target_ids):
            raise DataError(f"video {truth.video!r} frame {truth.frame}: a target id appears twice")
        return truth.target_ids
    if len(truth.classes) > 1:
        raise DataError(f"video {truth.video!r} frame {truth.frame}: {len(truth.classes)} targets without"
                        " target_ids; the encounter rate needs each target's identity")
    return np.zeros(len(truth.classes), dtype=np.int64)


def _video_fps(fps: float | Mapping[str, float], video: str) -> float:
    """The frame rate of `video`."""
    if not isinstance(fps, Mapping):
        return float(fps)
    if video not in fps:
        raise DataError(f"video {video!r}: no fps given")
    return float(fps[video])


def _longest_run(hits: list[tuple[int, int | None]], frames: list[int]) -> int:
    """Longest span (last - first + 1 video frames) of consecutive scored frames with a hit.

    `hits` maps a position in the video's sorted scored `frames` to the matched track id (or
    None when tracks are not required), for the positions where the target was matched.
    """
    longest, start, prev = 0, None, None
    for position, track in sorted(hits):
        continues = prev is not None and position == prev[0] + 1 and track == prev[1]
        start = start if continues else position
        longest = max(longest, frames[position] - frames[start] + 1)
        prev = (position, track)
    return longest


def encounter_rate(truths: Sequence[FrameTruth], predictions: Iterable[FramePredictions],
                   fps: float | Mapping[str, float], conf_threshold: float, iou_threshold: float = 0.5,
                   min_seconds: float = 3.0, same_track: bool = False) -> EncounterRate:
    """Share of targets detected on a run of consecutive scored frames lasting >= `min_seconds`.

    Definition: the predictions with score >= `conf_threshold` are matched to the targets per
    frame (greedy, one-to-one, same class, IoU >= `iou_threshold`). A target's run is a maximal
    sequence of consecutive scored frames of its video (consecutive in the sorted list of that
    video's scored frames, so with every 4th frame scored, frames 0, 4, 8, ...) on each of which
    the target is present and matched; with `same_track`, also by detections of one track id.
    A run of scored frames f_first..f_last spans f_last - f_first + 1 video frames. The target
    is detected when its longest run spans >= `min_seconds` * fps frames; e.g. at 30 fps,
    scoring every frame, frames 0..89 are 3 s.

    Args:
        truths: One per scored frame; `target_ids` needed where a frame holds several targets.
        predictions: At most one per scored frame; `track_ids` needed with `same_track`.
        fps: Frame rate, one for all videos or per video name.
        conf_threshold: Minimum score of a detection (e.g. `Metrics.conf_best_f1`).
        iou_threshold: Minimum IoU of a match.
        min_seconds: Duration of a detected encounter (3 s in the paper).
        same_track: Require one track id over the run (a tracked encounter).

    Returns:
        The `EncounterRate`, targets sorted by (video, target_id).

    Raises:
        DataError: A video without fps, unnamed multiple targets, or missing track ids.
    """
    pairs = sorted(pair_frames(truths, predictions), key=lambda pair: pair[0].key)
    frames: dict[str, list[int]] = defaultdict(list)
    hits: dict[tuple[str, int], list[tuple[int, int | None]]] = defaultdict(list)
    shown: dict[tuple[str, int], int] = defaultdict(int)
    for truth, pred in pairs:
        pred = pred.above(conf_threshold)
        if same_track and pred.track_ids is None and len(pred.scores):
            raise DataError(f"video {pred.video!r} frame {pred.frame}: same_track needs predicted track_ids")
        position = len(frames[truth.video])
        frames[truth.video].append(truth.frame)
        _, gt_match = match_frame(truth.boxes_xyxy, truth.classes, pred.boxes_xyxy, pred.scores, pred.classes,
                                  np.array([iou_threshold]))
        for target, match in zip(_target_ids(truth).tolist(), gt_match[:, 0].tolist(), strict=True):
            shown[truth.video, target] += 1
            if match >= 0:
                track = int(pred.track_ids[match]) if same_track else None
                hits[truth.video, target].append((position, track))
    results = []
    for (video, target), count in sorted(shown.items()):
        rate = _video_fps(fps, video)
        span = _longest_run(hits[video, target], frames[video])
        results.append(TargetEncounter(video, target, count, span, span / rate, span >= min_seconds * rate))
    detected = sum(t.detected for t in results)
    return EncounterRate(results, detected, detected / len(results) if results else None)
