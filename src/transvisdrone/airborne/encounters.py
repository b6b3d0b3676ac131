"""AOT encounters and their detection: the airborne-level half of the challenge's metrics.

An encounter is a run of one planned object's ground-truth rows (range known) within
`MAX_RANGE_M`, per flight and object in frame order, split where the frame number jumps by more
than `MAX_GAP` (two missing frames keep it, three split it). It is valid with >= `MIN_ROWS`
rows and a minimum range <= `MAX_MIN_RANGE_M`. Detection is judged on sliding windows of
`WINDOW` rows (gaps collapse): from the window's last row on, the detection criterion is the
share of matched rows in the window and the tracking criterion the most rows matched by one
track id / `WINDOW`. The encounter is detected at the first row where the criterion reaches
`MIN_CRITERION`, and that counts when the range there is >= `DETECT_RANGE_M` or the latency
from the encounter's first frame is < `FAST_FRAMES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .io import AotGroundTruth

MAX_RANGE_M = 700.0
MAX_GAP = 3
MIN_ROWS = 30
MAX_MIN_RANGE_M = 330.0
WINDOW = 30
MIN_CRITERION = 0.5
DETECT_RANGE_M = 300.0
FAST_FRAMES = 30

HORIZON_NAMES = ("below", "mixed", "above")


@dataclass
class Encounter:
    """One encounter of a planned object.

    Attributes:
        flight: Flight id.
        object_id: Object id (e.g. "Airplane1").
        rows: Array[R] int ground-truth rows in frame order.
        frames: Array[R] int their frame numbers.
        ranges_m: Array[R] float their ranges in metres.
        horizon: "below" (mean is_above_horizon == -1), "above" (== 1) or "mixed".
        valid: Counted in EDR (>= `MIN_ROWS` rows and minimum range <= `MAX_MIN_RANGE_M`).
    """

    flight: str
    object_id: str
    rows: np.ndarray
    frames: np.ndarray
    ranges_m: np.ndarray
    horizon: str
    valid: bool


@dataclass
class EncounterDetection:
    """When an encounter was first detected by one criterion; None fields when never.

    Attributes:
        row: Position in the encounter's rows where the criterion first reached `MIN_CRITERION`.
        frame: Its frame number.
        range_m: The object's range there, metres.
        latency_frames: Frames since the encounter's first frame.
        detected: The detection counts (range >= `DETECT_RANGE_M` or latency < `FAST_FRAMES`).
    """

    row: int | None
    frame: int | None
    range_m: float | None
    latency_frames: int | None
    detected: bool


def find_encounters(gt: AotGroundTruth) -> list[Encounter]:
    """All encounters (valid or not) of the planned objects, ordered by object then frame."""
    rows = np.flatnonzero(~np.isnan(gt.row_range_m) & (gt.row_range_m <= MAX_RANGE_M))
    frames = gt.image_frame[gt.row_image[rows]]
    order = np.lexsort((frames, gt.row_object[rows]))
    rows, frames = rows[order], frames[order]
    objects = gt.row_object[rows]
    split = np.flatnonzero((np.diff(objects) != 0) | (np.diff(frames) > MAX_GAP)) + 1
    encounters = []
    for seg_rows, seg_frames in zip(np.split(rows, split), np.split(frames, split), strict=True):
        if len(seg_rows) == 0:
            continue
        ranges = gt.row_range_m[seg_rows]
        horizon = float(gt.row_horizon[seg_rows].mean())
        name = "below" if horizon == -1 else "above" if horizon == 1 else "mixed"
        flight, object_id = gt.objects[gt.row_object[seg_rows[0]]]
        encounters.append(Encounter(flight, object_id, seg_rows, seg_frames, ranges, name,
                                    len(seg_rows) >= MIN_ROWS and float(ranges.min()) <= MAX_MIN_RANGE_M))
    return encounters


def _windowed(hits: np.ndarray) -> np.ndarray:
    """Array[R] float: share of hits in the `WINDOW` rows ending at each row (0 before the first
    full window)."""
    csum = np.concatenate(([0.0], np.cumsum(hits, dtype=np.float64)))
    out = np.zeros(len(hits))
    out[WINDOW - 1:] = (csum[WINDOW:] - csum[:-WINDOW]) / WINDOW
    return out


def _first_detection(encounter: Encounter, criterion: np.ndarray) -> EncounterDetection:
    reached = np.flatnonzero(criterion >= MIN_CRITERION)
    if len(reached) == 0:
        return EncounterDetection(None, None, None, None, False)
    i = int(reached[0])
    range_m = float(encounter.ranges_m[i])
    latency = int(encounter.frames[i] - encounter.frames[0])
    return EncounterDetection(i, int(encounter.frames[i]), range_m, latency,
                              range_m >= DETECT_RANGE_M or latency < FAST_FRAMES)


def pairs_by_encounter(encounters: list[Encounter], num_rows: int, pair_row: np.ndarray,
                       pair_track: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split (row, track) matches by encounter.

    Args:
        encounters: The encounters (their rows are disjoint).
        num_rows: Number of ground-truth rows N.
        pair_row: Array[M] int, row of each kept (row, detection) match.
        pair_track: Array[M] int, track of that detection.

    Returns:
        Per encounter, (positions in its rows, tracks) of the matches that fall in it.
    """
    encounter_of = np.full(num_rows, -1, dtype=np.int64)
    position = np.zeros(num_rows, dtype=np.int64)
    for e, encounter in enumerate(encounters):
        encounter_of[encounter.rows] = e
        position[encounter.rows] = np.arange(len(encounter.rows))
    owner = encounter_of[pair_row]
    order = np.argsort(owner, kind="stable")
    bounds = np.searchsorted(owner[order], np.arange(len(encounters) + 1))
    return [(position[pair_row[order[a:b]]], pair_track[order[a:b]])
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def detect_encounter(encounter: Encounter, positions: np.ndarray,
                     tracks: np.ndarray) -> tuple[EncounterDetection, EncounterDetection]:
    """Judge one encounter by the detection and the tracking criterion.

    Args:
        encounter: The encounter.
        positions: Array[m] int, position in the encounter's rows of each match by a kept detection.
        tracks: Array[m] int, that detection's track.

    Returns:
        (detection-only, tracking) results.
    """
    matched = np.zeros(len(encounter.rows), dtype=bool)
    matched[positions] = True
    tracking = np.zeros(len(encounter.rows))
    for track in np.unique(tracks):
        hits = np.zeros(len(encounter.rows), dtype=bool)  # a row matched twice by one track counts once
        hits[positions[tracks == track]] = True
        tracking = np.maximum(tracking, _windowed(hits))
    return _first_detection(encounter, _windowed(matched)), _first_detection(encounter, tracking)
