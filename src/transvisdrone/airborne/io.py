"""Reading the Airborne Object Tracking (AOT) challenge's `groundtruth.json` and `results.json`
into flat arrays for `transvisdrone.airborne.metrics`.

Ground truth: `{"samples": {flight_id: {"metadata": {...}, "entities": [entity, ...]}}}`, one
entity per (image, object) and one without `id` for an image without objects. An entity holds
`img_name`, `blob: {frame, range_distance_m}` (NaN or null range = unplanned object, e.g. a
bird), `id`, `bb: [left, top, w, h]` in pixels and `labels: {is_above_horizon: 1 | 0 | -1}`
(absent = 0, unclear). Results: `[{"img_name", "detections": [{"x", "y", "w", "h", "s",
"track_id", "n"}]}]` with (x, y) the box centre in pixels and `s` the score.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..json_file import read_json
from ..metrics.match import MAX_BOXES_PER_FRAME

__all__ = ["AotDetections", "AotGroundTruth", "load_groundtruth", "load_results", "parse_groundtruth",
           "parse_results"]


@dataclass
class AotGroundTruth:
    """Ground truth as arrays over images (I) and object rows (N: one per object per image).

    Attributes:
        flights: Flight ids, in file order.
        image_names: List[I] image names (unique across flights).
        image_flight: Array[I] int index into `flights`.
        image_frame: Array[I] int frame number.
        row_image: Array[N] int index into `image_names`.
        row_object: Array[N] int index into `objects`.
        row_box_ltwh: Array[N, 4] float `[left, top, w, h]`, pixels.
        row_range_m: Array[N] float range in metres, NaN for unplanned objects.
        row_horizon: Array[N] int `is_above_horizon`.
        objects: (flight id, object id) of each object.
    """

    flights: list[str]
    image_names: list[str]
    image_flight: np.ndarray
    image_frame: np.ndarray
    row_image: np.ndarray
    row_object: np.ndarray
    row_box_ltwh: np.ndarray
    row_range_m: np.ndarray
    row_horizon: np.ndarray
    objects: list[tuple[str, str]]


@dataclass
class AotDetections:
    """Detections as arrays over detections (D).

    Attributes:
        image: Array[D] int index into `AotGroundTruth.image_names`.
        box_ltwh: Array[D, 4] float `[left, top, w, h]`, pixels.
        score: Array[D] float.
        track: Array[D] int index into `tracks`.
        tracks: (flight id, track id) of each track; track ids are per flight.
    """

    image: np.ndarray
    box_ltwh: np.ndarray
    score: np.ndarray
    track: np.ndarray
    tracks: list[tuple[str, object]]


def _number(value: object, where: str, what: str) -> float:
    """A JSON number (null counts as NaN) as float."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise DataError(f"{where}: {what} must be a number, got {value!r}")
    try:
        return float(value)
    except ValueError as err:
        raise DataError(f"{where}: {what} must be a number, got {value!r}") from err


def _entity(entity: object, where: str) -> tuple[str, int, tuple | None]:
    """(img_name, frame, (object id, box, range, horizon) or None for an image without objects)."""
    if not isinstance(entity, dict) or "img_name" not in entity or not isinstance(entity.get("blob"), dict):
        raise DataError(f"{where}: expected an object with img_name and blob")
    frame = _number(entity["blob"].get("frame"), where, "blob.frame")
    if not math.isfinite(frame):
        raise DataError(f"{where}: blob.frame is missing")
    if entity.get("id") is None:
        return str(entity["img_name"]), int(frame), None
    box = entity.get("bb")
    if not isinstance(box, list) or len(box) != 4:
        raise DataError(f"{where}: object {entity['id']!r} needs bb = [left, top, w, h]")
    ltwh = [_number(v, where, "bb") for v in box]
    range_m = _number(entity["blob"].get("range_distance_m"), where, "blob.range_distance_m")
    horizon = int(_number((entity.get("labels") or {}).get("is_above_horizon", 0), where, "is_above_horizon"))
    return str(entity["img_name"]), int(frame), (str(entity["id"]), ltwh, range_m, horizon)


def parse_groundtruth(document: object, source: str = "groundtruth") -> AotGroundTruth:
    """Flatten a parsed `groundtruth.json`; `source` names it in error messages."""
    samples = document.get("samples") if isinstance(document, dict) else None
    if not isinstance(samples, dict) or not samples:
        raise DataError(f"{source}: expected {{\"samples\": {{flight_id: {{\"entities\": [...]}}}}}}")
    images: dict[str, int] = {}
    image_flight, image_frame, rows = [], [], []
    objects: dict[tuple[str, str], int] = {}
    per_image: dict[str, int] = {}
    for f, (flight, sample) in enumerate(samples.items()):
        entities = sample.get("entities") if isinstance(sample, dict) else None
        if not isinstance(entities, list):
            raise DataError(f"{source}: samples[{flight!r}] has no entities list")
        for i, entity in enumerate(entities):
            where = f"{source}: samples[{flight!r}].entities[{i}]"
            name, frame, obj = _entity(entity, where)
            if name not in images:
                images[name] = len(images)
                image_flight.append(f)
                image_frame.append(frame)
            elif image_flight[images[name]] != f or image_frame[images[name]] != frame:
                raise DataError(f"{where}: image {name!r} already seen with another flight or frame")
            if obj is not None:
                key = (str(flight), obj[0])
                rows.append((images[name], objects.setdefault(key, len(objects)), *obj[1:]))
                per_image[name] = per_image.get(name, 0) + 1
                if per_image[name] > MAX_BOXES_PER_FRAME:
                    raise DataError(f"{where}: image {name!r} has over {MAX_BOXES_PER_FRAME} objects")
    if not images:
        raise DataError(f"{source}: no images in any flight")
    n = len(rows)
    return AotGroundTruth(
        flights=[str(k) for k in samples], image_names=list(images),
        image_flight=np.array(image_flight, np.int64),
        image_frame=np.array(image_frame, np.int64), row_image=np.array([r[0] for r in rows], np.int64),
        row_object=np.array([r[1] for r in rows], np.int64),
        row_box_ltwh=np.array([r[2] for r in rows], np.float64).reshape(n, 4),
        row_range_m=np.array([r[3] for r in rows], np.float64),
        row_horizon=np.array([r[4] for r in rows], np.int64),
        objects=list(objects))


def _detection(det: object, where: str) -> tuple[list[float], float, object]:
    """([left, top, w, h], score, track id) of one detection."""
    if not isinstance(det, dict):
        raise DataError(f"{where}: expected an object")
    missing = [k for k in ("x", "y", "w", "h", "s", "track_id") if k not in det]
    if missing:
        no_track = "track_id" in missing
        hint = " (without a tracker, use the detection's rank n as its track_id)" if no_track else ""
        raise DataError(f"{where}: missing {', '.join(missing)}{hint}")
    x, y, w, h, s = (_number(det[k], where, k) for k in ("x", "y", "w", "h", "s"))
    track = det["track_id"]
    if not isinstance(track, int | str) or isinstance(track, bool):
        raise DataError(f"{where}: track_id must be an integer or a string, got {track!r}")
    return [x - w / 2, y - h / 2, w, h], s, track


def parse_results(document: object, groundtruth: AotGroundTruth, source: str = "results") -> AotDetections:
    """Flatten a parsed `results.json` against its ground truth; `source` names it in errors."""
    if not isinstance(document, list):
        raise DataError(f"{source}: expected a list of {{\"img_name\", \"detections\"}}")
    image_index = {name: i for i, name in enumerate(groundtruth.image_names)}
    seen: set[str] = set()
    image, boxes, scores, track = [], [], [], []
    tracks: dict[tuple[str, object], int] = {}
    for i, entry in enumerate(document):
        where = f"{source}: [{i}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("detections", []), list):
            raise DataError(f"{where}: expected {{\"img_name\": ..., \"detections\": [...]}}")
        name = str(entry.get("img_name"))
        if name not in image_index:
            raise DataError(f"{where}: image {name!r} is not in the ground truth")
        if name in seen:
            raise DataError(f"{where}: image {name!r} is listed twice")
        seen.add(name)
        if len(entry.get("detections", [])) > MAX_BOXES_PER_FRAME:
            raise DataError(f"{where}: image {name!r} has over {MAX_BOXES_PER_FRAME} detections")
        flight = groundtruth.flights[groundtruth.image_flight[image_index[name]]]
        for j, det in enumerate(entry.get("detections", [])):
            box, score, track_id = _detection(det, f"{where}.detections[{j}] ({name})")
            image.append(image_index[name]), boxes.append(box), scores.append(score)
            track.append(tracks.setdefault((flight, track_id), len(tracks)))
    return AotDetections(np.array(image, np.int64), np.array(boxes, np.float64).reshape(-1, 4),
                         np.array(scores, np.float64), np.array(track, np.int64), list(tracks))


def load_groundtruth(path: str | Path) -> AotGroundTruth:
    """Read `groundtruth.json` (or `.json.gz`)."""
    return parse_groundtruth(read_json(path, "ground-truth"), str(path))


def load_results(path: str | Path, groundtruth: AotGroundTruth) -> AotDetections:
    """Read `results.json` (or `.json.gz`) for the images of `groundtruth`."""
    return parse_results(read_json(path, "results"), groundtruth, str(path))
