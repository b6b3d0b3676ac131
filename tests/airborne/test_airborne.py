"""AOT airborne metrics on hand-made ground truth whose right answers are worked out below."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from transvisdrone.airborne.encounters import find_encounters
from transvisdrone.airborne.io import load_groundtruth, load_results, parse_groundtruth, parse_results
from transvisdrone.airborne.match import extend_to_area, extended_iou, match_detections
from transvisdrone.airborne.metrics import evaluate_airborne, sweep_min_score
from transvisdrone.errors import ConfigError, DataError

FAR_AWAY = (1500.0, 1500.0, 20.0, 20.0)  # empty sky


def image(flight: str, frame: int) -> str:
    return f"{flight}_{frame:04d}.png"


def obj(flight: str, obj_id: str, frames: list[int] | range, ltwh: tuple, ranges: object = None,
        horizon: object = 1) -> list[dict]:
    """Entities of one object; `ranges` / `horizon` are a constant or a function of the frame
    (`ranges` None = unplanned)."""
    def at(value: object, f: int) -> object:
        return value(f) if callable(value) else value

    return [{"time": f * 100_000_000, "flight_id": flight, "img_name": image(flight, f), "id": obj_id,
             "blob": {"frame": f, "range_distance_m": math.nan if ranges is None else at(ranges, f)},
             "bb": list(ltwh), "labels": {"is_above_horizon": at(horizon, f)}} for f in frames]


def groundtruth(frames: dict[str, int], objects: list[dict]) -> dict:
    """A groundtruth.json document: `frames` per flight, an empty entity where a frame has no object."""
    resolution = {"height": 2048, "width": 2448}
    samples = {f: {"metadata": {"fps": 10, "number_of_frames": n, "resolution": resolution}, "entities": []}
               for f, n in frames.items()}
    for entity in objects:
        samples[entity["flight_id"]]["entities"].append(entity)
    for flight, n in frames.items():
        used = {e["blob"]["frame"] for e in samples[flight]["entities"]}
        samples[flight]["entities"] += [{"time": f * 100_000_000, "flight_id": flight,
                                         "img_name": image(flight, f), "blob": {"frame": f}}
                                        for f in range(n) if f not in used]
    return {"metadata": {}, "samples": samples}


def results(detections: list[tuple]) -> list[dict]:
    """A results.json document from (flight, frame, [left, top, w, h], score, track_id) tuples."""
    by_image: dict[str, list] = {}
    for flight, frame, (left, top, w, h), score, track in detections:
        dets = by_image.setdefault(image(flight, frame), [])
        dets.append({"n": len(dets), "x": left + w / 2, "y": top + h / 2, "w": w, "h": h, "s": score,
                     "track_id": track})
    return [{"img_name": name, "detections": dets} for name, dets in by_image.items()]


def score(gt_doc: dict, dets: list[tuple], **kwargs: object) -> dict:
    gt = parse_groundtruth(gt_doc)
    return evaluate_airborne(gt, parse_results(results(dets), gt), **kwargs)


def test_extended_iou_on_tiny_boxes() -> None:
    # 2 x 8 (16 px²) scaled by sqrt(100 / 16) = 2.5 about its centre (1, 4): 5 x 20
    assert extend_to_area(np.array([[0.0, 0, 2, 8]])).tolist() == [[-1.5, -6.0, 5.0, 20.0]]
    assert extend_to_area(np.array([[0.0, 0, 5, 20]])).tolist() == [[0.0, 0.0, 5.0, 20.0]]  # already 100 px²
    # a 5 x 5 object at (100, 100) becomes 10 x 10 about (102.5, 102.5); a 2 x 2 detection centred
    # 3 px to the right becomes 10 x 10 about (105.5, 102.5): overlap 7 x 10, IoU 70 / 130.
    # Plain IoU would be 1 / 28 (overlap 0.5 x 2): neither a match nor a false positive.
    tiny = extended_iou(np.array([[100.0, 100, 5, 5]]), np.array([[104.5, 101.5, 2, 2]]))
    assert tiny[0, 0] == pytest.approx(70 / 130)
    # a 20 x 20 object is not extended, nor is a 4 x 4 detection inside it: IoU 16 / 400
    large = extended_iou(np.array([[0.0, 0, 20, 20]]), np.array([[8.0, 8, 4, 4]]))
    assert large[0, 0] == pytest.approx(0.04)
    gt = parse_groundtruth(groundtruth({"f": 2}, obj("f", "Drone1", [0], (100, 100, 5, 5), 200) +
                                       obj("f", "Airplane1", [1], (0, 0, 20, 20), 200)))
    dets = parse_results(results([("f", 0, (104.5, 101.5, 2, 2), 0.9, 1), ("f", 1, (8, 8, 4, 4), 0.9, 2)]),
                         gt)
    matches = match_detections(gt, dets)
    assert list(zip(matches.pair_row.tolist(), matches.pair_detection.tolist(), strict=True)) == [(0, 0)]
    assert not matches.false_positive.any()  # 0.04 >= 0.02 is not "no match" either


def test_encounter_gaps_ranges_and_horizon() -> None:
    objects = (
        obj("f", "Airplane1", [f for f in range(50) if f not in (20, 21)], (0, 0, 30, 30),
            lambda f: 600 - 8 * f)
        + obj("f", "Airplane2", [f for f in range(70) if f not in (30, 31, 32)], (100, 0, 30, 30), 320, -1)
        + obj("f", "Helicopter1", range(40), (200, 0, 30, 30), lambda f: 400 + f)  # never within 330 m
        + obj("f", "Airplane3", range(60), (300, 0, 30, 30), lambda f: 900 - 10 * f, lambda f: f % 2 * 2 - 1)
        + obj("f", "Bird1", range(60), (400, 0, 10, 10)))  # unplanned: no encounter
    gt = parse_groundtruth(groundtruth({"f": 70}, objects))
    found = {(e.object_id, int(e.frames[0])): e for e in find_encounters(gt)}
    # two missing frames (19 -> 22) keep Airplane1 whole: 48 rows; three (29 -> 33) split Airplane2
    assert {k: (len(e.rows), e.valid) for k, e in found.items()} == {
        ("Airplane1", 0): (48, True), ("Airplane2", 0): (30, True), ("Airplane2", 33): (37, True),
        ("Helicopter1", 0): (40, False), ("Airplane3", 20): (40, True)}  # rows beyond 700 m (f < 20) left out
    horizons = [found["Airplane1", 0].horizon, found["Airplane2", 33].horizon, found["Airplane3", 20].horizon]
    assert horizons == ["above", "below", "mixed"]
    report = evaluate_airborne(gt, parse_results([], gt))
    assert (report["encounters_found"], report["encounters"], report["edr"]) == (5, 4, 0.0)
    by_horizon = {h: g["encounters"] for h, g in report["by_horizon"].items()}
    assert by_horizon == {"below": 2, "mixed": 1, "above": 1}
    assert report["afdr_max_range_m"] == 700 and report["fppi"] == 0.0  # Airplane3 enters at 700 m


def test_detection_range_and_latency_rules() -> None:
    close = lambda f: 320 - 2 * f  # noqa: E731  (242 m at the end)
    objects = (obj("f", "Close", range(40), (0, 0, 30, 30), close)
               + obj("f", "Late", range(40), (100, 0, 30, 30), close)
               + obj("f", "Far", range(40), (200, 0, 30, 30), lambda f: 500 - 5 * f)
               + obj("f", "Gappy", [f for f in range(40) if f not in (5, 6)], (300, 0, 30, 30), close))
    dets = ([("f", f, (0, 0, 30, 30), 0.9, 1) for f in range(40)]
            + [("f", f, (300, 0, 30, 30), 0.9, 4) for f in range(40) if f not in (5, 6)]
            + [("f", f, (100, 0, 30, 30), 0.9, 2) for f in range(20, 40)]
            + [("f", f, (200, 0, 30, 30), 0.9, 3) for f in range(20, 40)])
    report = score(groundtruth({"f": 40}, objects), dets)
    by_object = {e["object"]: e for e in report["encounter_list"]}
    # Close: every row matched, first full window at row 29: latency 29 < 30 counts at 262 m
    assert (by_object["Close"]["detection_frame"], by_object["Close"]["detected"]) == (29, True)
    # Late: matched from frame 20; the window ending at row i holds i - 19 hits, 15 at row 34:
    # 252 m < 300 m and latency 34 >= 30 -> not counted
    assert (by_object["Late"]["detection_frame"], by_object["Late"]["detection_range_m"]) == (34, 252)
    assert by_object["Late"]["detected"] is False
    # Far: the same timing at 500 - 5 * 34 = 330 m >= 300 m counts
    assert (by_object["Far"]["detection_range_m"], by_object["Far"]["detected"]) == (330, True)
    # Gappy: windows run over rows, so with frames 5 and 6 missing, row 29 is frame 31: too late at 258 m
    assert (by_object["Gappy"]["detection_frame"], by_object["Gappy"]["detected"]) == (31, False)
    assert report["edr"] == 0.5 and report["edr_detection"] == 0.5
    # AFDR: rows up to 500 m (all 158): 40 + 20 + 20 + 38 matched
    assert (report["afdr_matched"], report["afdr_objects"]) == (118, 158)


def test_track_id_changes() -> None:
    ranges = lambda f: 500 - 5 * f  # noqa: E731
    objects = (obj("f", "Switching", range(40), (0, 0, 30, 30), ranges)
               + obj("f", "Once", range(40), (100, 0, 30, 30), ranges))
    dets = ([("f", f, (0, 0, 30, 30), 0.9, f // 10) for f in range(40)]  # a new track every 10 frames
            + [("f", f, (100, 0, 30, 30), 0.9, "A" if f < 15 else "B") for f in range(40)])
    report = score(groundtruth({"f": 40}, objects), dets)
    by_object = {e["object"]: e for e in report["encounter_list"]}
    # detection criterion: 30/30 at row 29 for both; tracking: at most 10 of one track in a window
    assert by_object["Switching"]["detected_detection_only"] is True
    assert by_object["Switching"]["detected"] is False
    # A holds rows 0-14 and B rows 15-39: 15/30 = 0.5 in the window ending at row 29
    assert (by_object["Once"]["detected"], by_object["Once"]["detection_frame"]) == (True, 29)
    assert (report["edr"], report["edr_detection"]) == (0.5, 1.0)


def test_false_positives_birds_fppi_and_hfar() -> None:
    objects = (obj("f1", "Bird1", range(10), (500, 500, 20, 20))
               + obj("f1", "Airplane1", range(10), (100, 100, 30, 30), 500))
    dets = [("f1", 0, (500, 500, 20, 20), 0.9, 1),  # on the bird: not a false positive
            ("f1", 1, (100, 100, 30, 30), 0.9, 2),  # a match
            ("f1", 2, FAR_AWAY, 0.9, 3), ("f1", 3, FAR_AWAY, 0.9, 3),  # one track, two false positives
            ("f1", 4, FAR_AWAY, 0.3, 4),
            ("f1", 5, (124, 100, 30, 30), 0.9, 5),  # IoU 180 / 1620 = 0.11: neither match nor false
            ("f2", 0, FAR_AWAY, 0.9, 3)]  # track 3 again, but of another flight
    gt = groundtruth({"f1": 10, "f2": 10}, objects)
    report = score(gt, dets)
    # 4 false positives over 20 images; tracks (f1, 3), (f1, 4), (f2, 3) over 2 flights x 2 min
    assert (report["false_positives"], report["fppi"]) == (4, 0.2)
    assert (report["false_tracks"], report["hfar"]) == (3, pytest.approx(3 / (4 / 60)))
    assert report["encounters"] == 0 and report["edr"] is None  # 10 rows: no valid encounter
    strict = score(gt, dets, min_score=0.5)
    assert (strict["false_positives"], strict["false_tracks"], strict["detections"]) == (3, 2, 6)


def test_min_track_len_counts_from_the_first_kept_frame() -> None:
    objects = obj("f", "Airplane1", range(40), (0, 0, 30, 30), lambda f: 500 - 5 * f)
    dets = [("f", f, (0, 0, 30, 30), 0.2 if f == 10 else 0.9, 9) for f in range(10, 40)]
    gt = groundtruth({"f": 40}, objects)
    # track starts at frame 10; L = 5 keeps frames with f - 10 + 1 >= 5: 14..39
    report = score(gt, dets, min_track_len=5)
    assert report["detections"] == 26 and report["afdr"] == pytest.approx(26 / 40)
    # with the frame-10 detection filtered by score first, the track starts at 11: 15..39
    assert score(gt, dets, min_score=0.5, min_track_len=5)["detections"] == 25
    assert score(gt, dets)["detections"] == 30
    with pytest.raises(ConfigError):
        score(gt, dets, min_track_len=-1)


def test_score_sweep() -> None:
    gt_doc = groundtruth({"f": 40}, obj("f", "Airplane1", range(40), (0, 0, 30, 30), lambda f: 500 - 5 * f))
    gt = parse_groundtruth(gt_doc)
    dets = parse_results(results([("f", f, (0, 0, 30, 30), 0.6, 1) for f in range(40)]
                                 + [("f", 0, FAR_AWAY, 0.4, 2)]), gt)
    sweep = sweep_min_score(gt, dets, [0.0, 0.5, 0.95])
    assert [s["detections"] for s in sweep] == [41, 40, 0]
    assert [s["edr"] for s in sweep] == [1.0, 1.0, 0.0]
    assert [s["false_positives"] for s in sweep] == [1, 0, 0]
    assert "encounter_list" not in sweep[0]
    single = evaluate_airborne(gt, dets, min_score=0.5)
    assert sweep[1] == {k: v for k, v in single.items() if k != "encounter_list"}


def test_files_and_bad_input(tmp_path) -> None:
    gt_doc = groundtruth({"f": 3}, obj("f", "Airplane1", range(3), (0, 0, 30, 30), 400))
    gt_path, res_path = tmp_path / "groundtruth.json", tmp_path / "results.json"
    gt_path.write_text(json.dumps(gt_doc))
    res_path.write_text(json.dumps(results([("f", 1, (0, 0, 30, 30), 0.9, 1)])))
    gt = load_groundtruth(gt_path)
    dets = load_results(res_path, gt)
    assert (len(gt.image_names), len(gt.row_image), len(dets.score)) == (3, 3, 1)
    assert dets.box_ltwh.tolist() == [[0.0, 0.0, 30.0, 30.0]]  # centre -> left, top
    with pytest.raises(DataError, match="'nowhere.png' is not in the ground truth"):
        parse_results([{"img_name": "nowhere.png", "detections": []}], gt)
    with pytest.raises(DataError, match=r"detections\[0\].*missing track_id \(without a tracker"):
        no_track = {"x": 1, "y": 1, "w": 2, "h": 2, "s": 1}
        parse_results([{"img_name": image("f", 0), "detections": [no_track]}], gt)
    with pytest.raises(DataError, match=r"entities\[0\]: object 'A' needs bb"):
        no_box = {"img_name": "a", "id": "A", "blob": {"frame": 0}}
        parse_groundtruth({"samples": {"f": {"entities": [no_box]}}})
    with pytest.raises(DataError, match="expected"):
        parse_groundtruth({"metadata": {}})
    with pytest.raises(DataError, match="no images"):
        parse_groundtruth({"samples": {"f": {"entities": []}}})
    res_path.write_text("[{")
    with pytest.raises(DataError, match="results.json: not valid JSON"):
        load_results(res_path, gt)
    with pytest.raises(DataError, match="no such ground-truth file"):
        load_groundtruth(tmp_path / "missing.json")
