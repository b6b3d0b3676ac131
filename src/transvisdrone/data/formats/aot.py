"""Amazon Airborne Object Tracking (AOT) `groundtruth.json`; images at `Images/<flight_id>/<img_name>`.

Structure: `{"samples": {flight_id: {"metadata": {"fps", "resolution": {"height", "width"}, ...},
"entities": [{"blob": {"frame", "range_distance_m"}, "id", "bb": [left, top, w, h],
"labels": {"is_above_horizon"}, "img_name", ...}]}}}`. An entity without `id` marks a frame with no
object. Planned objects have a range; unplanned ones (birds, ...) have NaN. Each flight becomes one
video whose frame index is the rank of the frame number among the flight's frames.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import DataError
from ...json_file import read_json
from ..labels import Labels


@dataclass
class Flight:
    """One AOT flight: its frame files in order, labels and frame rate."""

    flight_id: str
    images: list[Path]
    labels: Labels
    fps: float


def load_groundtruth(path: Path) -> dict[str, Any]:
    """The `samples` mapping of a groundtruth.json file."""
    data = read_json(path, "AOT groundtruth")
    try:
        samples = data["samples"]
    except (KeyError, TypeError) as err:
        raise DataError(f"{path}: not an AOT groundtruth.json ({type(err).__name__}: {err})") from None
    if not isinstance(samples, dict):
        raise DataError(f"{path}: 'samples' must map flight ids to flights")
    return samples


def object_class(object_id: str, names: list[str]) -> int:
    """Class index of an AOT object id (`Airplane1` -> `airplane`); every object is class 0 with one name."""
    if len(names) == 1:
        return 0
    kind = re.sub(r"\d+$", "", object_id).lower()
    lowered = [n.lower() for n in names]
    if kind not in lowered:
        raise DataError(f"object {object_id!r}: class {kind!r} is not among names {names}")
    return lowered.index(kind)


def _entity_row(entity: dict[str, Any], names: list[str]) -> tuple[list[float], int, dict[str, Any]]:
    left, top, w, h = (float(v) for v in entity["bb"])
    rng = entity["blob"].get("range_distance_m")
    rng = math.nan if rng is None else float(rng)
    extras = {
        "track_id": entity["id"],
        "range_m": rng,
        "planned": not math.isnan(rng),
        "above_horizon": int(entity.get("labels", {}).get("is_above_horizon", 0)),
    }
    return [left, top, left + w, top + h], object_class(entity["id"], names), extras


def read_flight(
    source: Path, flight_id: str, flight: dict[str, Any], images_root: Path, names: list[str]
) -> Flight:
    """One flight of a groundtruth file as a `Flight` (frames with any entity are labelled).

    Per-box attributes: `track_id` (object id), `range_m` (NaN for unplanned), `planned`,
    `above_horizon` (1, 0 or -1).
    """
    frames: dict[int, list[dict[str, Any]]] = defaultdict(list)
    img_names: dict[int, str] = {}
    for k, entity in enumerate(flight.get("entities", [])):
        try:
            number = int(entity["blob"]["frame"])
            img_names[number] = entity["img_name"]
            if "id" in entity:
                frames[number].append(_entity_row(entity, names))
        except (KeyError, TypeError, ValueError, DataError) as err:
            raise DataError(f"{source}: flight {flight_id} entity {k}: malformed ({err})") from None
    if not img_names:
        raise DataError(f"{source}: flight {flight_id} has no entities")
    labels = Labels(f"{source} flight {flight_id}", rest_labelled=False)
    numbers = sorted(img_names)
    for index, number in enumerate(numbers):
        rows = frames.get(number, [])
        attributes = {
            key: np.asarray([r[2][key] for r in rows])
            for key in ("track_id", "range_m", "planned", "above_horizon")
        }
        labels.add(
            index,
            np.asarray([r[0] for r in rows], np.float32),
            np.asarray([r[1] for r in rows]),
            origin=f"{source} flight {flight_id} frame {number}",
            attributes=attributes,
        )
    fps = float(flight.get("metadata", {}).get("fps", 10.0))
    images = [images_root / flight_id / img_names[n] for n in numbers]
    return Flight(flight_id, images, labels, fps)
