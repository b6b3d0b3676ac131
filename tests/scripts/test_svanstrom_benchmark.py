"""The Svanström benchmark's data YAMLs (tools/make_svanstrom_yaml.py) and its false-alarm scoring."""

import csv
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from transvisdrone.config import ModelConfig
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.metrics.frames import FramePredictions, FrameTruth
from transvisdrone.models import build_model
from transvisdrone.weights.format import save_weights

ROOT = Path(__file__).resolve().parents[2]


def load_script(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_confuser_classes_label_each_confuser_object_with_its_class(shared_data: Path, tmp_path: Path) -> None:
    root = shared_data / "svanstrom"
    if not root.is_dir():
        pytest.skip(f"{root} is absent (the shared real data is not mounted)")
    script = ROOT / "tools" / "make_svanstrom_yaml.py"
    for name, flags in (("plain.yaml", []), ("four.yaml", ["--confuser-classes"])):
        subprocess.run([sys.executable, str(script), "--root", str(root), "--out", str(tmp_path / name), *flags],
                       check=True, capture_output=True)
    plain, four = (load_dataset_spec(tmp_path / n) for n in ("plain.yaml", "four.yaml"))
    assert plain.names == ["drone"] and four.names == ["drone", "bird", "airplane", "helicopter"]
    rows = {r["video"]: r for r in csv.DictReader((root / "manifest.csv").open())}
    for split in ("train", "val"):
        assert [e.pattern for e in four.splits[split]] == [e.pattern for e in plain.splits[split]]  # same split
        for entry in four.splits[split]:
            row = rows[entry.pattern]
            if row["object_class"] == "drone":
                assert (entry.class_name, entry.label_suffix) == (None, ".txt")
            else:
                assert (entry.class_name, entry.label_suffix) == (row["object_class"], ".objects.txt")
                assert (root / row["object_boxes"]).is_file()


def test_the_final_split_trains_on_train_and_val_but_not_on_demo_or_test_videos(shared_data: Path,
                                                                              tmp_path: Path) -> None:
    root = shared_data / "svanstrom"
    if not root.is_dir():
        pytest.skip(f"{root} is absent (the shared real data is not mounted)")
    script = ROOT / "tools" / "make_svanstrom_yaml.py"
    for name, flags in (("three.yaml", ["--three-way"]), ("final.yaml", ["--three-way", "--train-on-val"])):
        subprocess.run([sys.executable, str(script), "--root", str(root), "--out", str(tmp_path / name), *flags],
                       check=True, capture_output=True)
    three, final = (load_dataset_spec(tmp_path / n) for n in ("three.yaml", "final.yaml"))
    videos = {split: {e.pattern for e in spec.splits[split]} for spec in (three,) for split in spec.splits}
    demo = {"ir/IR_DRONE_011.mp4", "visible/V_DRONE_011.mp4"}  # the demo's clips, in val
    assert demo <= videos["val"]
    assert {e.pattern for e in final.splits["train"]} == videos["train"] | videos["val"] - demo
    assert {e.pattern for e in final.splits["test"]} == videos["test"]
    assert not videos["test"] & (videos["train"] | videos["val"])
    refused = subprocess.run([sys.executable, str(script), "--root", str(root), "--train-on-val",
                              "--out", str(tmp_path / "x.yaml")], capture_output=True, text=True)
    assert refused.returncode != 0 and "--train-on-val needs --three-way" in refused.stderr


class BirdVideo:
    """Stands in for a confuser video labelled with its own object (`configs/svanstrom-4class.yaml`)."""

    def boxes(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        return np.array([[48, 48, 62, 62]], np.float32), np.ones(1, np.int64)


def test_ablation_scoring_counts_and_locates_false_alarms_on_confuser_frames() -> None:
    ablation = load_script(ROOT / "benchmarks" / "ablation.py")
    truths = [FrameTruth("ir/IR_BIRD_011", 0, np.zeros((0, 4), np.float32), np.zeros(0, np.int64)),
              FrameTruth("ir/IR_DRONE_011", 0, np.array([[10, 10, 20, 20]], np.float32), np.zeros(1, np.int64))]
    drone = FramePredictions("ir/IR_DRONE_011", 0, truths[1].boxes_xyxy, np.array([0.8], np.float32),
                             np.zeros(1, np.int64))

    def on_bird(boxes: np.ndarray) -> FramePredictions:
        return FramePredictions("ir/IR_BIRD_011", 0, boxes, np.full(len(boxes), 0.9, np.float32),
                                np.zeros(len(boxes), np.int64))

    objects = {"ir/IR_BIRD_011": BirdVideo()}
    clean = ablation.score(truths, [on_bird(np.zeros((0, 4), np.float32)), drone], objects)
    alarm = ablation.score(truths, [on_bird(np.array([[50, 50, 60, 60]], np.float32)), drone], objects)
    assert clean["fppi_confusers"] == 0.0 and alarm["fppi_confusers"] == 1.0
    assert clean["ap50"] == pytest.approx(1.0) and clean["recall"] == 1.0
    assert alarm["fppi_by_confuser"] == {"bird": 1.0} and alarm["false_alarms_on_object"] == 1.0
    assert clean["false_alarms_on_object"] is None  # no false alarm to locate
    # recall at a false-alarm budget: the drone (0.8) ranks below the false alarm (0.9), which a
    # budget of 0.1 per frame on one confuser frame does not allow
    assert clean["recall_at_fppi"] == {"0.1": 1.0, "0.01": 1.0}
    assert alarm["recall_at_fppi"] == {"0.1": 0.0, "0.01": 0.0}


def test_ablation_scores_the_thermal_and_the_visible_videos_apart() -> None:
    ablation = load_script(ROOT / "benchmarks" / "ablation.py")
    box = np.array([[10, 10, 20, 20]], np.float32)
    truths = [FrameTruth("ir/IR_DRONE_011", 0, box, np.zeros(1, np.int64)),
              FrameTruth("visible/V_DRONE_011", 0, box, np.zeros(1, np.int64))]
    found = FramePredictions("ir/IR_DRONE_011", 0, box, np.array([0.8], np.float32), np.zeros(1, np.int64))
    missed = FramePredictions("visible/V_DRONE_011", 0, box + 30, np.array([0.9], np.float32), np.zeros(1, np.int64))
    row = ablation.score(truths, [found, missed])
    assert row["ap50_by_camera"] == {"ir": pytest.approx(1.0), "visible": 0.0}
    assert 0.0 < row["ap50"] < 1.0
    assert "AP50 visible" in ablation.format_false_alarms({"arm": row})


def test_ablation_scores_a_run_at_another_input_size_than_its_own(tmp_path: Path, monkeypatch) -> None:
    ablation = load_script(ROOT / "benchmarks" / "ablation.py")
    run, out = tmp_path / "arm", tmp_path / "results"
    run.mkdir()
    out.mkdir()
    shutil.copy(ROOT / "src" / "transvisdrone" / "assets" / "transvisdrone-n-t5-svanstrom.safetensors",
                run / "best.safetensors")
    # the run's training log is gone: its budget comes from its earlier row
    (out / "arm.json").write_text(json.dumps({**dict.fromkeys(ablation.BUDGET_KEYS), "img_size": 320}))
    box = np.array([[10, 10, 20, 20]], np.float32)
    scored = SimpleNamespace(truths=[FrameTruth("ir/IR_DRONE_011", 0, box, np.zeros(1, np.int64))],
                             predictions=[FramePredictions("ir/IR_DRONE_011", 0, box, np.array([0.8], np.float32),
                                                           np.zeros(1, np.int64))])
    sizes = []
    monkeypatch.setattr(ablation, "evaluate_videos",
                        lambda detector, videos, every, settings, progress: sizes.append(settings.img_size) or scored)

    larger = ablation.evaluate_arm(run, [], 60, {}, out, img_size=480)
    own = ablation.evaluate_arm(run, [], 60, {}, out)

    assert sizes == [480, 320]
    assert (larger["img_size"], larger["trained_img_size"]) == (480, 320)
    assert own["img_size"] == 320 and "trained_img_size" not in own
    assert [ablation.row_name(run, False, 480), ablation.row_name(run, True, 480), ablation.row_name(run, False)] == [
        "arm-img480", "arm-img480-augment", "arm"]


def test_ablation_scores_a_native_window_run_at_each_videos_own_resolution(tmp_path: Path, monkeypatch) -> None:
    ablation = load_script(ROOT / "benchmarks" / "ablation.py")
    native, letterboxed = tmp_path / "native", tmp_path / "letterboxed"
    model = build_model(ModelConfig.preset("n", width_multiple=0.125, num_frames=1))
    save_weights(model, native / "best.safetensors", {"img_size": "320", "native_windows": "true"})
    save_weights(model, letterboxed / "best.safetensors", {"img_size": "320"})
    calls, format_table = [], ablation.format_table
    monkeypatch.setattr(ablation, "validation_videos",
                        lambda data=ablation.DATA, native=False: [SimpleNamespace(name=f"source {native}")])
    monkeypatch.setattr(ablation, "evaluate_arm", lambda run, videos, every, objects, out, augment, img_size,
                        native: calls.append((run.name, videos[0].name, img_size, native)) or {"native": native})
    monkeypatch.setattr(ablation, "format_table", lambda rows: "")
    ablation.evaluate_runs([native, letterboxed], None, 60, tmp_path / "out")
    ablation.evaluate_runs([native], None, 60, tmp_path / "out", img_size=384)
    assert calls == [("native", "source True", None, True), ("letterboxed", "source False", None, False),
                     ("native", "source False", 384, False)]
    assert json.loads((tmp_path / "out" / "native.json").read_text())["native"] is True
    row = {"num_frames": 5, "img_size": 320, "native": True, "ap50": 0.5, "ap50_coco": 0.5, "precision": 0.5,
           "recall": 0.5, "fppi_confusers": 0.1, "recall_by_size": {"<16": 0.5}, "fps": None}
    assert "| arm | 5 | 320 native |" in format_table({"arm": row})
