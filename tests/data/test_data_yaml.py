"""Data YAML files, presets, opening splits and validating labels against the videos."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from transvisdrone.cli import main
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.issues import Issues
from transvisdrone.data.presets import preset_splits
from transvisdrone.data.sources import load_split
from transvisdrone.errors import ConfigError, DataError


def _copy_video(synth_yaml: Path, folder: Path, name: str, labels: str | None) -> None:
    """One synthetic video as `folder/name.mp4`, with `labels` as its label file (None: no file)."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(synth_yaml.parent / "synth_000.mp4", folder / f"{name}.mp4")
    if labels is not None:
        (folder / f"{name}.txt").write_text(labels)


def _yaml(folder: Path, text: str) -> Path:
    path = folder / "data.yaml"
    path.write_text(text)
    return path


def test_svanstrom_example_yaml(
    shared_data: Path, tmp_path: Path, cache_dir: str, capsys: pytest.CaptureFixture[str]
) -> None:
    root = shared_data / "svanstrom"
    if not root.is_dir():
        pytest.skip(f"{root} is absent (the shared real data is not mounted)")
    path = _yaml(tmp_path, f"format: dogfight\nroot: {root}\nnames: [drone]\ntest: [ir/IR_DRONE_00*.mp4]\n")
    videos = load_split(load_dataset_spec(path), "test", cache_dir)
    assert [v.name for v in videos] == [f"ir/IR_DRONE_00{i}" for i in range(1, 10)]
    first = videos[0]
    assert (
        first.frame_size == (256, 320) and first.num_frames == 301 and first.frame(300).shape == (256, 320, 3)
    )
    assert len(first.labels.boxes) == 301 and first.boxes(0)[0].tolist() == [[27, 118, 55, 134]]
    assert main(["data", "check", str(path), "--json", "--cache-dir", cache_dir]) == 0  # cache already built
    test = json.loads(capsys.readouterr().out)["splits"]["test"]
    assert (test["videos"], test["frames"], test["labelled_frames"], test["boxes"]) == (9, 2788, 2788, 2788)


def test_relative_root_negative_and_unlabelled_entries(
    synth_yaml: Path, tmp_path: Path, cache_dir: str
) -> None:
    data = tmp_path / "videos"
    _copy_video(synth_yaml, data, "drone", "0,1,10,10,20,20\n")
    _copy_video(synth_yaml, data, "bird", "")
    _copy_video(synth_yaml, data / "extra", "raw", None)
    (tmp_path / "cfg").mkdir()
    path = _yaml(
        tmp_path / "cfg",
        "format: dogfight\nroot: ../videos\nnames: [drone]\n"
        "train: ['*.mp4', {path: extra/*.mp4, unlabelled: true}]\n",
    )
    videos = {v.name: v for v in load_split(load_dataset_spec(path), "train", cache_dir)}
    assert set(videos) == {"bird", "drone", "extra/raw"}
    assert videos["bird"].is_labelled(5) and not videos["bird"].labels.boxes
    assert not videos["extra/raw"].is_labelled(0)
    assert videos["drone"].is_labelled(3) and len(videos["drone"].boxes(0)[0]) == 1


def test_entry_class_and_label_suffix_give_confuser_boxes_a_class(
    synth_yaml: Path, tmp_path: Path, cache_dir: str
) -> None:
    _copy_video(synth_yaml, tmp_path, "drone", "0,1,10,10,20,20\n")
    _copy_video(synth_yaml, tmp_path, "bird", "")  # no drone in the bird video
    (tmp_path / "bird.objects.txt").write_text("2,1,30,30,40,44\n")
    path = _yaml(tmp_path, "format: dogfight\nnames: [drone, bird]\n"
                 "train: [drone.mp4, {path: bird.mp4, label_suffix: .objects.txt, class: bird}]\n")
    videos = {v.name: v for v in load_split(load_dataset_spec(path), "train", cache_dir)}
    boxes, classes = videos["bird"].boxes(2)
    assert boxes.tolist() == [[30, 30, 40, 44]] and classes.tolist() == [1]
    assert videos["bird"].is_labelled(0) and not len(videos["bird"].boxes(0)[0])  # no line: known empty
    assert videos["drone"].boxes(0)[1].tolist() == [0]  # the default class is the first name


def test_missing_label_file_is_an_error_naming_it(synth_yaml: Path, tmp_path: Path, cache_dir: str) -> None:
    _copy_video(synth_yaml, tmp_path, "lonely", None)
    path = _yaml(tmp_path, "format: dogfight\nroot: .\nnames: [drone]\ntrain: ['*.mp4']\n")
    with pytest.raises(
        DataError, match=r"lonely.txt: label file not found \(mark the entry `unlabelled: true`"
    ):
        load_split(load_dataset_spec(path), "train", cache_dir)


@pytest.mark.parametrize(
    "labels, message",
    [
        ("30,1,1,1,5,5\n", r"v.txt:1: frame 30 is beyond the video \(24 frames"),
        ("0,1,1,1,5,5\n2,1,4,4,4,9\n", r"v.txt:2: frame 2: box 1 \[4.0, 4.0, 4.0, 9.0\] has zero area"),
        ("3,1,200,10,220,20\n", r"v.txt:1: frame 3: box 1 .* lies wholly outside the 128x96 frame"),
        ("0,1,1,1,x,5\n", r"v.txt:1: expected comma-separated numbers"),
    ],
)
def test_label_errors_name_file_line_and_frame(
    synth_yaml: Path, tmp_path: Path, cache_dir: str, labels: str, message: str
) -> None:
    _copy_video(synth_yaml, tmp_path, "v", labels)
    path = _yaml(tmp_path, "format: dogfight\nroot: .\nnames: [drone]\ntrain: [v.mp4]\n")
    with pytest.raises(DataError, match=message):
        load_split(load_dataset_spec(path), "train", cache_dir)


def test_skip_mode_drops_bad_items_and_counts_them(synth_yaml: Path, tmp_path: Path, cache_dir: str) -> None:
    _copy_video(synth_yaml, tmp_path, "a", "0,1,-5,-5,10,10\n1,1,4,4,4,9\n2,1,1,1,5,5\n")
    _copy_video(synth_yaml, tmp_path, "b", "0,1,1,2\n")
    (tmp_path / "c.mp4").write_bytes(b"not a video")
    (tmp_path / "c.txt").write_text("")
    path = _yaml(tmp_path, "format: dogfight\nroot: .\nnames: [drone]\ntrain: ['*.mp4']\n")
    issues = Issues("skip")
    videos = load_split(load_dataset_spec(path), "train", cache_dir, issues)
    assert [v.name for v in videos] == ["a"] and len(issues) == 3
    a = videos[0]
    assert (
        a.boxes(0)[0].tolist() == [[0, 0, 10, 10]] and a.labels.num_clipped == 1
    )  # past the border: clipped
    assert 1 not in a.labels.boxes and 2 in a.labels.boxes  # only the bad frame is dropped
    with pytest.warns(UserWarning, match="skipped 3 bad data item"):
        issues.warn()


@pytest.mark.parametrize(
    "text, message",
    [
        ("format: coco\nnames: [drone]\n", "format must be one of"),
        ("format: dogfight\nnames: drone\n", "names must be a non-empty list"),
        ("format: dogfight\nnames: [drone]\ntrian: [a]\n", "unknown key.*trian"),
        ("format: dogfight\nnames: [drone]\nroot: nowhere\n", "root 'nowhere' is not a folder"),
        ("format: dogfight\nnames: [drone]\ntrain: [{path: a, span: [0.6, 0.5]}]\n", "span must be"),
        ("format: dogfight\nnames: [drone]\ntrain: [{path: a, unlabeled: true}]\n", "unknown key.*unlabeled"),
        ("format: dogfight\nnames: [drone]\npreset: visdrone\n", "unknown preset 'visdrone'"),
        ("format: mot\nnames: [drone]\npreset: nps\n", "preset 'nps' needs format dogfight or yolo"),
        ("format: dogfight\nnames: [drone]\ntrain: [{path: a, class: bird}]\n", "class 'bird' is not in names"),
        ("format: dogfight\nnames: [drone]\ntrain: [{path: a, label_suffix: .json}]\n", "label_suffix must"),
        ("format: mot\nnames: [drone, bird]\ntrain: [{path: a, class: bird}]\n", "only used by format dogfight"),
    ],
)
def test_bad_yaml_is_a_config_error(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_dataset_spec(_yaml(tmp_path, text))


def test_pattern_matching_nothing(tmp_path: Path) -> None:
    spec = load_dataset_spec(_yaml(tmp_path, "format: dogfight\nnames: [drone]\ntest: ['*.mp4']\n"))
    with pytest.raises(ConfigError, match=r"entry '\*.mp4' matches no dogfight source"):
        load_split(spec, "test")


def test_presets_encode_the_published_protocols(synth_yaml: Path, tmp_path: Path, cache_dir: str) -> None:
    nps = preset_splits("nps", "dogfight")
    assert (len(nps["train"]), len(nps["val"]), len(nps["test"])) == (36, 4, 10)
    assert nps["train"][0] == "Clip_001*" and nps["val"][0] == "Clip_037*" and nps["test"][-1] == "Clip_050*"
    assert preset_splits("nps", "yolo")["test"][0] == "**/Clip_041_*"
    for name in ("Video_001", "Video_011"):
        _copy_video(synth_yaml, tmp_path, name, "0,1,1,1,5,5\n20,1,1,1,5,5\n")
    spec = load_dataset_spec(
        _yaml(tmp_path, "format: dogfight\nroot: .\nnames: [drone]\npreset: fl-drones\n")
    )
    train, test = load_split(spec, "train", cache_dir), load_split(spec, "test", cache_dir)
    assert [v.name for v in train] == ["Video_001", "Video_011"] and spec.splits["val"] == []
    assert train[0].frames_of_interest() == range(0, 12) and test[0].frames_of_interest() == range(12, 24)
    aot = preset_splits("aot", "aot")
    assert aot["val"] == ["val_flights.txt"]


def _png(path: Path, size: tuple[int, int] = (48, 64)) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.full((*size, 3), 90, np.uint8))


def test_yolo_mot_and_aot_splits(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    yolo = tmp_path / "yolo"
    for clip in (41, 42):
        for f in range(1, 4):
            _png(yolo / "images" / "test" / f"Clip_{clip:03d}_{f:05d}.png")
    (yolo / "labels" / "test").mkdir(parents=True)
    (yolo / "labels" / "test" / "Clip_041_00002.txt").write_text("0 0.5 0.5 0.25 0.25\n")
    (yolo / "labels" / "test" / "Clip_042_00001.txt").write_text("")
    spec = load_dataset_spec(
        _yaml(yolo, "format: yolo\nroot: .\nnames: [drone]\npreset: nps\ntest: ['**/Clip_04[12]_*']\n")
    )
    videos = load_split(spec, "test")
    assert [v.name for v in videos] == ["images/test/Clip_041", "images/test/Clip_042"]
    assert videos[0].boxes(1)[0].tolist() == [[24, 18, 40, 30]] and videos[0].num_frames == 3

    seq = tmp_path / "mot" / "seq1"
    for f in range(1, 5):
        _png(seq / "img1" / f"{f:06d}.jpg")
    (seq / "gt").mkdir()
    (seq / "gt" / "gt.txt").write_text("2,1,10,10,8,6,1,1,1\n")
    (seq / "seqinfo.ini").write_text("[Sequence]\nframeRate=25\n")
    spec = load_dataset_spec(_yaml(tmp_path / "mot", "format: mot\nroot: .\nnames: [drone]\ntrain: [seq*]\n"))
    (mot,) = load_split(spec, "train")
    assert (mot.name, mot.fps, mot.num_frames) == ("seq1", 25.0, 4) and mot.boxes(1)[0].tolist() == [
        [10, 10, 18, 16]
    ]

    aot = tmp_path / "aot"
    entities = [
        {
            "blob": {"frame": f, "range_distance_m": 300.0},
            "id": "Drone1",
            "bb": [5, 5, 10, 8],
            "img_name": f"{f}.png",
        }
        for f in (1, 2, 3)
    ]
    (aot).mkdir()
    (aot / "groundtruth.json").write_text(
        json.dumps({"samples": {"flightA": {"entities": entities}, "flightB": {"entities": entities[:1]}}})
    )
    for flight in ("flightA", "flightB"):
        for f in (1, 2, 3):
            _png(aot / "Images" / flight / f"{f}.png")
    (aot / "train_flights.txt").write_text("flightA\n")
    (aot / "val_flights.txt").write_text("flightB\n")
    (aot / "test_flights.txt").write_text("flightC\n")
    path = _yaml(aot, "format: aot\nroot: .\nnames: [airborne]\npreset: aot\n")
    spec = load_dataset_spec(path)
    (flight,) = load_split(spec, "train")
    assert flight.name == "flightA" and flight.boxes(2)[0].tolist() == [[5, 5, 15, 13]]
    assert [v.name for v in load_split(spec, "val")] == ["flightB"]
    with pytest.raises(DataError, match="test_flights.txt: flight\\(s\\) flightC are not in"):
        load_split(spec, "test")
    (aot / "test_flights.txt").write_text("flightA\n")
    (aot / "Images" / "flightA" / "3.png").unlink()
    assert main(["data", "check", str(path), "--cache-dir", str(tmp_path / "cache")]) == 1
    assert "flightA: 1 frame file(s) missing or empty" in capsys.readouterr().out
