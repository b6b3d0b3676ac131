"""Airborne Object Tracking (AOT) output of `transvisdrone val`: results.json and challenge metrics.

For a data YAML of format `aot`, the scored frames' detections are written in the challenge's
results format, `[{"img_name", "detections": [{"n", "x", "y", "w", "h", "s", "track_id"}]}]`
with (x, y) the box centre in pixels, and scored by `transvisdrone.airborne.metrics` against the
split's ground truth restricted to the scored images (so FPPI counts only images that were
run, and flights outside the split do not enter HFAR).

Track ids come from `stream.tracker.ByteTracker`, one tracker per flight fed the scored frames in order.
Detections the tracker leaves without an id (scores under its low threshold, a tentative
track's first frame) each get an id of their own, `UNTRACKED_BASE + k`, so every detection is
kept and none is merged with another into a shared track.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..data.dataset_yaml import DatasetSpec
from ..data.formats.aot import load_groundtruth as load_samples
from ..errors import DataError
from ..inference.postprocess import Detections
from ..metrics.frames import FramePredictions
from ..stream.tracker import ByteTracker
from ..stream.writers import aot_entry
from .io import parse_groundtruth, parse_results
from .metrics import evaluate_airborne, sweep_min_score

__all__ = ["RESULTS_NAME", "UNTRACKED_BASE", "aot_results", "evaluate_aot", "flight_image_names",
           "track_flight"]

RESULTS_NAME = "aot_results.json"
#: Track ids of detections the tracker did not assign start here (tracker ids start at 1).
UNTRACKED_BASE = 1_000_000
#: Extra operating points reported under `sweep`.
SWEEP_SCORES = (0.1, 0.25, 0.5, 0.75, 0.9)
TRACK_IDS = ("ByteTracker (transvisdrone.stream.tracker) per flight over the scored frames; detections it leaves"
             f" unassigned get ids of their own from {UNTRACKED_BASE}")


def flight_image_names(samples: dict[str, Any], flight_id: str, source: Path) -> list[str]:
    """The image names of one flight by video frame index (rank of the frame number), as `read_flight`."""
    names: dict[int, str] = {}
    for k, entity in enumerate(samples[flight_id].get("entities", [])):
        try:
            names[int(entity["blob"]["frame"])] = str(entity["img_name"])
        except (KeyError, TypeError, ValueError) as err:
            raise DataError(f"{source}: flight {flight_id} entity {k}: malformed ({err})") from None
    return [names[n] for n in sorted(names)]


def _match_kept(full: Detections, kept: Detections) -> list[int]:
    """Indices into `full` of the rows of `kept` (a subset of `full`'s rows in order)."""
    indices, start = [], 0
    for box, score in zip(kept.boxes_xyxy, kept.scores, strict=True):
        same = np.flatnonzero(np.all(full.boxes_xyxy[start:] == box, axis=1) & (full.scores[start:] == score))
        indices.append(start + int(same[0]))
        start = indices[-1] + 1
    return indices


def track_flight(predictions: Sequence[FramePredictions]) -> list[np.ndarray]:
    """Track ids for the detections of one flight's scored frames (in increasing frame order)."""
    tracker, untracked, out = ByteTracker(), UNTRACKED_BASE, []
    for pred in predictions:
        full = Detections(pred.boxes_xyxy, pred.scores, pred.classes)
        kept, ids = tracker.update(full, pred.frame)
        track = np.full(len(full), -1, dtype=np.int64)
        track[_match_kept(full, kept)] = ids
        for i in np.flatnonzero(track < 0):
            track[i], untracked = untracked, untracked + 1
        out.append(track)
    return out


def aot_results(predictions: Sequence[FramePredictions], samples: dict[str, Any], source: Path,
                names: list[str]) -> list[dict[str, object]]:
    """The results.json entries of the scored frames, one per image, flights and frames in order."""
    by_flight: dict[str, list[FramePredictions]] = defaultdict(list)
    for pred in predictions:
        by_flight[pred.video].append(pred)
    results = []
    for flight, preds in by_flight.items():
        if flight not in samples:
            raise DataError(f"{source}: flight {flight!r} of the predictions is not in the groundtruth file")
        image_names = flight_image_names(samples, flight, source)
        preds = sorted(preds, key=lambda p: p.frame)
        for pred, track in zip(preds, track_flight(preds), strict=True):
            if not 0 <= pred.frame < len(image_names):
                raise DataError(f"{source}: flight {flight!r} has no frame index {pred.frame}")
            results.append(aot_entry(image_names[pred.frame], pred.boxes_xyxy, pred.scores, pred.classes, track,
                                     names))
    return results


def _scored_groundtruth(samples: dict[str, Any], results: list[dict[str, object]]) -> dict[str, Any]:
    """The groundtruth document restricted to the scored images (and so to the split's flights)."""
    scored = {str(r["img_name"]) for r in results}
    subset = {}
    for flight, sample in samples.items():
        entities = [e for e in sample.get("entities", []) if str(e.get("img_name")) in scored]
        if entities:
            subset[flight] = {**sample, "entities": entities}
    return {"samples": subset}


def evaluate_aot(spec: DatasetSpec, predictions: Sequence[FramePredictions], out_dir: Path,
                 min_score: float | None, every: int | None = None) -> dict[str, object]:
    """Write `<out_dir>/aot_results.json` and score it with the AOT challenge metrics.

    Args:
        spec: The data YAML (format aot); `spec.annotations` is the groundtruth.json.
        predictions: One per scored frame; `video` is the flight id, `frame` the frame index.
        out_dir: Output folder.
        min_score: The headline operating point (val passes the best-F1 confidence); None = 0.
            Scores are written unrounded so that this threshold keeps what it selected.
        every: The scoring stride, for a note when encounters cannot be followed frame by frame.

    Returns:
        metrics.json's `airborne` section: `evaluate_airborne`'s report at `min_score` plus
        `sweep` (other thresholds), `track_ids` (how ids were made) and `results` (the file).
    """
    if spec.annotations is None:
        raise DataError(f"{spec.path}: AOT metrics need format aot with a groundtruth file")
    samples = load_samples(spec.annotations)
    results = aot_results(predictions, samples, spec.annotations, spec.names)
    if not results:
        raise DataError(f"{spec.path}: no scored AOT image to write results for")
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / RESULTS_NAME
    path.write_text(json.dumps(results) + "\n", encoding="utf-8")
    gt = parse_groundtruth(_scored_groundtruth(samples, results), str(spec.annotations))
    dets = parse_results(results, gt, str(path))
    score = 0.0 if min_score is None else float(min_score)
    report: dict[str, object] = {**evaluate_airborne(gt, dets, min_score=score),
                                 "sweep": sweep_min_score(gt, dets, SWEEP_SCORES),
                                 "track_ids": TRACK_IDS, "results": str(path)}
    if every is not None and every > 1:
        report["note"] = (f"scored one frame in {every}: encounters have fewer rows (30 needed) and split at"
                          " gaps over 3 frames; EDR follows the challenge protocol only with --every 1")
    return report
