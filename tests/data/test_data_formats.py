"""Annotation formats: the real Dogfight/NPS files, YOLO, AOT and MOT layouts, and their errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from transvisdrone.data.formats.aot import load_groundtruth, read_flight
from transvisdrone.data.formats.dogfight import read_dogfight, write_dogfight
from transvisdrone.data.formats.mot import read_mot
from transvisdrone.data.formats.yolo import group_frames, read_yolo_labels, yolo_label_path
from transvisdrone.errors import DataError


def _totals(folder: Path) -> tuple[int, int, int]:
    files = sorted(folder.glob("*.txt"))
    labels = [read_dogfight(f) for f in files]
    return len(files), sum(len(lb.boxes) for lb in labels), sum(lb.num_boxes for lb in labels)


@pytest.mark.parametrize(
    "folder, expected",
    [
        ("NPS-Drones-Dataset", (50, 45_097, 59_201)),
        ("FL-Drones-Dataset", (14, 20_017, 20_893)),
    ],
)
def test_real_dogfight_annotations(shared_data: Path, folder: str, expected: tuple[int, int, int]) -> None:
    path = shared_data / "dogfight-annotations" / folder
    if not path.is_dir():
        pytest.skip(f"{path} is absent (the shared real data is not mounted)")
    assert _totals(path) == expected


def test_real_svanstrom_labels_match_manifest(shared_data: Path) -> None:
    manifest = shared_data / "svanstrom" / "manifest.csv"
    if not manifest.is_file():
        pytest.skip(f"{manifest} is absent (the shared real data is not mounted)")
    rows = [r for r in csv.DictReader(manifest.open()) if r["object_class"] == "drone"][::10]
    for row in rows:
        labels = read_dogfight(shared_data / "svanstrom" / row["labels"])
        assert len(labels.boxes) == int(row["labelled_frames"]), row["video"]
        assert labels.rest_labelled
    confuser = next(r for r in csv.DictReader(manifest.open()) if r["object_class"] == "bird")
    negative = read_dogfight(shared_data / "svanstrom" / confuser["labels"])
    assert not negative.boxes and negative.is_labelled(0)  # empty file: no target in any frame
    objects = read_dogfight(shared_data / "svanstrom" / confuser["object_boxes"], class_index=1)
    assert len(objects.boxes) == int(confuser["labelled_frames"])  # the bird's own box, as class 1
    assert all(c.tolist() == [1] for c in objects.classes.values())


def test_dogfight_round_trip_and_semantics(tmp_path: Path) -> None:
    path = tmp_path / "v.txt"
    write_dogfight(
        path, {3: np.array([[1, 2, 10, 12], [20, 20, 30, 25]]), 5: np.zeros((0, 4)), 0: [[4, 4, 9, 9]]}
    )
    assert path.read_text() == "0,1,4,4,9,9\n3,2,1,2,10,12,20,20,30,25\n"
    labels = read_dogfight(path)
    assert labels.boxes[3].tolist() == [[1, 2, 10, 12], [20, 20, 30, 25]]
    assert labels.is_labelled(1) and len(labels.get(1)[0]) == 0  # left out = no target
    assert labels.where(3) == f"{path}:2"


@pytest.mark.parametrize(
    "text, message",
    [
        ("0,1,1,2,3\n", "n = 1 boxes needs 6 values, got 5"),
        ("0,1,1,2,3,4\nx,1,1,2,3,4\n", ":2: expected comma-separated numbers"),
        ("1.5,1,1,2,3,4\n", "integer frame"),
        ("-1,1,1,2,3,4\n", "must be >= 0"),
        ("4,1,1,2,3,4\n4,1,1,2,3,4\n", "frame 4 appears twice"),
    ],
)
def test_dogfight_malformed_lines_name_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(DataError, match=message) as err:
        read_dogfight(path)
    assert str(path) in str(err.value)


def test_dogfight_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="label file not found"):
        read_dogfight(tmp_path / "nope.txt")


def _write_frames(folder: Path, name: str, count: int, size: tuple[int, int] = (40, 60)) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(count):
        paths.append(folder / f"{name}_{i + 1:05d}.png")
        cv2.imwrite(str(paths[-1]), np.full((*size, 3), i * 10, np.uint8))
    return paths


def test_yolo_layout_groups_clips_and_denormalises(tmp_path: Path) -> None:
    images = _write_frames(tmp_path / "images" / "train", "Clip_001", 3) + _write_frames(
        tmp_path / "images" / "train", "Clip_002", 2
    )
    labels_dir = tmp_path / "labels" / "train"
    labels_dir.mkdir(parents=True)
    (labels_dir / "Clip_001_00002.txt").write_text("0 0.5 0.5 0.2 0.25\n")
    (labels_dir / "Clip_001_00003.txt").write_text("")
    groups = group_frames(images[::-1])
    assert list(groups) == ["Clip_001", "Clip_002"] and groups["Clip_001"] == images[:3]
    assert yolo_label_path(images[1]) == labels_dir / "Clip_001_00002.txt"
    labels = read_yolo_labels("Clip_001", groups["Clip_001"], (40, 60))
    assert np.allclose(labels.boxes[1], [[24, 15, 36, 25]])
    assert labels.is_labelled(2) and len(labels.get(2)[0]) == 0
    assert read_yolo_labels("Clip_002", groups["Clip_002"], (40, 60)) is None  # no label file at all
    (labels_dir / "Clip_002_00001.txt").write_text("0 0.5 0.5\n")
    with pytest.raises(DataError, match=r"Clip_002_00001.txt:1: expected 'cls cx cy w h'"):
        read_yolo_labels("Clip_002", groups["Clip_002"], (40, 60))
    with pytest.raises(DataError, match="expected a name like"):
        group_frames([tmp_path / "frame.png"])


def _aot_groundtruth(tmp_path: Path) -> Path:
    entity = {"time": 0, "flight_id": "f1", "labels": {"is_above_horizon": 1}}
    entities = [
        {
            **entity,
            "blob": {"frame": 3, "range_distance_m": 250.0},
            "id": "Airplane1",
            "bb": [10, 20, 30, 10],
            "img_name": "c.png",
        },
        {
            **entity,
            "blob": {"frame": 3, "range_distance_m": None},
            "id": "Bird2",
            "bb": [50, 50, 4, 4],
            "img_name": "c.png",
            "labels": {"is_above_horizon": -1},
        },
        {**entity, "blob": {"frame": 1}, "img_name": "a.png"},
        {
            **entity,
            "blob": {"frame": 2, "range_distance_m": 260.0},
            "id": "Airplane1",
            "bb": [11, 20, 30, 10],
            "img_name": "b.png",
        },
    ]
    data = {
        "metadata": {},
        "samples": {
            "f1": {"metadata": {"fps": 10.0, "resolution": {"height": 80, "width": 90}}, "entities": entities}
        },
    }
    path = tmp_path / "groundtruth.json"
    path.write_text(json.dumps(data).replace("null", "NaN"))
    return path


def test_aot_flight_frames_classes_and_attributes(tmp_path: Path) -> None:
    path = _aot_groundtruth(tmp_path)
    samples = load_groundtruth(path)
    flight = read_flight(path, "f1", samples["f1"], tmp_path / "Images", ["drone"])
    assert [p.name for p in flight.images] == ["a.png", "b.png", "c.png"] and flight.fps == 10.0
    assert (
        flight.labels.is_labelled(0) and len(flight.labels.get(0)[0]) == 0
    )  # entity without id: empty frame
    assert flight.labels.boxes[2].tolist() == [[10, 20, 40, 30], [50, 50, 54, 54]]
    attrs = flight.labels.attributes[2]
    assert attrs["planned"].tolist() == [True, False] and attrs["track_id"].tolist() == ["Airplane1", "Bird2"]
    assert attrs["above_horizon"].tolist() == [1, -1] and np.isnan(attrs["range_m"][1])
    multi = read_flight(path, "f1", samples["f1"], tmp_path / "Images", ["airplane", "bird"])
    assert multi.labels.classes[2].tolist() == [0, 1]
    with pytest.raises(DataError, match="flight f1 entity 0: malformed.*'airplane' is not among names"):
        read_flight(path, "f1", samples["f1"], tmp_path / "Images", ["drone", "bird"])
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(DataError, match="not an AOT groundtruth.json"):
        load_groundtruth(tmp_path / "bad.json")


def test_mot_one_based_frames_ignore_rows_and_classes(tmp_path: Path) -> None:
    gt = tmp_path / "gt.txt"
    gt.write_text("1,7,10,20,5,6,1,1,0.9\n1,8,0,0,3,3,0,1,1\n3,7,12,20,5,6,1,2,0.5\n")
    labels = read_mot(gt, num_classes=1)
    assert sorted(labels.boxes) == [0, 2] and labels.boxes[0].tolist() == [[10, 20, 15, 26]]
    assert labels.attributes[2]["track_id"].tolist() == [7] and labels.is_labelled(1)
    assert read_mot(gt, num_classes=2).classes[2].tolist() == [1]
    gt.write_text("0,1,1,1,2,2,1,1,1\n")
    with pytest.raises(DataError, match="gt.txt:1: frame must be an integer >= 1"):
        read_mot(gt, 1)
