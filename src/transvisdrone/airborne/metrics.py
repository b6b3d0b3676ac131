"""Airborne Object Tracking (AOT) challenge metrics, as the challenge's airborne-metrics code
computes them (the TransVisDrone paper, §5.2-5.3, reports FPPI and encounter rates on AOT).

- Detections with score < `min_score` are dropped first, then (with `min_track_len` L > 0)
  those whose frame minus their track's first frame, plus 1, is < L.
- Matching uses the extended IoU (`airborne.match.extended_iou`): match at IoU >= 0.2, not
  one-to-one. A false positive has IoU < 0.02 with every object of its image, unplanned ones
  (birds) included.
- FPPI = false positives / images in the ground truth. HFAR = distinct (flight, track_id) pairs
  with a false positive / (flights x 2 min), per flight hour. AFDR = matched / (image, planned
  object) pairs with range in [0, the largest range seen in a valid encounter].
- EDR = detected / valid encounters (`airborne_encounters`), by the tracking criterion (the
  official EDR, `edr`) and the detection-only one (`edr_detection`), overall and split by
  horizon class.

Usage::

    gt = load_groundtruth("groundtruth.json")
    report = evaluate_airborne(gt, load_results("results.json", gt), min_score=0.5)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import ConfigError
from .encounters import (
    HORIZON_NAMES,
    Encounter,
    EncounterDetection,
    detect_encounter,
    find_encounters,
    pairs_by_encounter,
)
from .io import AotDetections, AotGroundTruth, load_groundtruth, load_results
from .match import AotMatches, keep_detections, match_detections

__all__ = ["evaluate_airborne", "load_groundtruth", "load_results", "sweep_min_score"]

#: Every flight counts as this long for HFAR, whatever its number of frames.
FLIGHT_HOURS = 2.0 / 60.0


def _rate(detected: int, total: int) -> float | None:
    return detected / total if total else None


def _encounter_entry(encounter: Encounter, by_detection: EncounterDetection,
                     by_tracking: EncounterDetection) -> dict[str, object]:
    return {"flight": encounter.flight, "object": encounter.object_id,
            "first_frame": int(encounter.frames[0]),
            "last_frame": int(encounter.frames[-1]), "rows": len(encounter.rows),
            "min_range_m": float(encounter.ranges_m.min()), "max_range_m": float(encounter.ranges_m.max()),
            "horizon": encounter.horizon, "detected": by_tracking.detected,
            "detected_detection_only": by_detection.detected, "detection_frame": by_tracking.frame,
            "detection_range_m": by_tracking.range_m, "latency_frames": by_tracking.latency_frames}


def _encounter_rates(entries: list[dict[str, object]]) -> dict[str, object]:
    """EDR (tracking and detection-only) overall and per horizon class."""
    def rates(group: list[dict[str, object]]) -> dict[str, object]:
        tracked = sum(bool(e["detected"]) for e in group)
        detected = sum(bool(e["detected_detection_only"]) for e in group)
        return {"encounters": len(group), "detected": tracked, "edr": _rate(tracked, len(group)),
                "detected_detection_only": detected, "edr_detection": _rate(detected, len(group))}

    return {**rates(entries), "by_horizon": {h: rates([e for e in entries if e["horizon"] == h])
                                             for h in HORIZON_NAMES}}


def _summarise(gt: AotGroundTruth, dets: AotDetections, matches: AotMatches, encounters: list[Encounter],
               min_score: float, min_track_len: int) -> dict[str, object]:
    """Every metric at one operating point; the matches and encounters are computed once."""
    keep = keep_detections(gt, dets, min_score, min_track_len)
    false_positive = matches.false_positive & keep
    false_tracks = len(np.unique(dets.track[false_positive]))
    pair_kept = keep[matches.pair_detection]
    pair_row = matches.pair_row[pair_kept]
    row_matched = np.zeros(len(gt.row_image), dtype=bool)
    row_matched[pair_row] = True

    valid = [e for e in encounters if e.valid]
    max_range = max((float(e.ranges_m.max()) for e in valid), default=None)
    afdr_rows = np.zeros(len(gt.row_image), dtype=bool)
    if max_range is not None:
        afdr_rows = (gt.row_range_m >= 0) & (gt.row_range_m <= max_range)  # NaN (unplanned) compares False
    pair_track = dets.track[matches.pair_detection[pair_kept]]
    pairs = pairs_by_encounter(valid, len(gt.row_image), pair_row, pair_track)
    entries = [_encounter_entry(e, *detect_encounter(e, *p)) for e, p in zip(valid, pairs, strict=True)]
    afdr_matched = int(row_matched[afdr_rows].sum())
    return {
        "min_score": float(min_score), "min_track_len": int(min_track_len),
        "flights": len(gt.flights), "images": len(gt.image_names), "detections": int(keep.sum()),
        "false_positives": int(false_positive.sum()),
        "fppi": float(false_positive.sum() / len(gt.image_names)),
        "false_tracks": false_tracks, "hfar": false_tracks / (len(gt.flights) * FLIGHT_HOURS),
        "afdr": _rate(afdr_matched, int(afdr_rows.sum())), "afdr_matched": afdr_matched,
        "afdr_objects": int(afdr_rows.sum()), "afdr_max_range_m": max_range,
        "encounters_found": len(encounters), **_encounter_rates(entries), "encounter_list": entries,
    }


def _check(min_score: float, min_track_len: int) -> None:
    if not np.isfinite(min_score):
        raise ConfigError(f"min_score must be a finite number, got {min_score}")
    if min_track_len < 0:
        raise ConfigError(f"min_track_len must be >= 0 (0 = off), got {min_track_len}")


def evaluate_airborne(gt: AotGroundTruth, dets: AotDetections, min_score: float = 0.0,
                      min_track_len: int = 0) -> dict[str, object]:
    """The AOT metrics at one operating point.

    Args:
        gt: Ground truth (`load_groundtruth`).
        dets: Detections (`load_results`).
        min_score: Detections with a lower score are dropped before anything else.
        min_track_len: Track-length filter L, 0 = off.

    Returns:
        A JSON-ready dict: `fppi`, `hfar` (per flight hour), `afdr`, `edr` (tracking, official),
        `edr_detection`, the counts behind them (`false_positives`, `false_tracks`, `encounters`,
        `detected`, ...), `by_horizon` ({below, mixed, above} -> encounters, edr, edr_detection)
        and `encounter_list` (one entry per valid encounter). Rates without a denominator are None.

    Raises:
        ConfigError: A non-finite `min_score` or a negative `min_track_len`.
    """
    _check(min_score, min_track_len)
    return _summarise(gt, dets, match_detections(gt, dets), find_encounters(gt), min_score, min_track_len)


def sweep_min_score(gt: AotGroundTruth, dets: AotDetections, min_scores: Sequence[float],
                    min_track_len: int = 0) -> list[dict[str, object]]:
    """`evaluate_airborne` at each score threshold (matching and encounters computed once).

    Returns:
        One dict per threshold, in the given order, without `encounter_list`.
    """
    for score in min_scores:
        _check(score, min_track_len)
    matches, encounters = match_detections(gt, dets), find_encounters(gt)
    out = []
    for score in min_scores:
        summary = _summarise(gt, dets, matches, encounters, float(score), min_track_len)
        summary.pop("encounter_list")
        out.append(summary)
    return out
