"""The three-way protocol's scoring rows, split check and test-look log (benchmarks/protocol.py)."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_svanstrom_benchmark import load_script

from transvisdrone.metrics.frames import FramePredictions, FrameTruth
from transvisdrone.metrics.predictions_file import write_predictions_file

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "configs" / "svanstrom-3way.yaml"


@pytest.fixture(scope="module")
def protocol():
    return load_script(ROOT / "benchmarks" / "protocol.py")


def video_names(split: str) -> tuple[str, str]:
    """A drone video and a confuser video of `split`, as predictions files name them."""
    names = [Path(v).with_suffix("").as_posix() for v in yaml.safe_load(DATA.read_text())[split]]
    return next(n for n in names if "DRONE" in n), next(n for n in names if "DRONE" not in n)


def predictions_file(path: Path, drone: str, confuser: str) -> Path:
    """Four drone frames found exactly, and one false alarm at 0.9 on each of two confuser frames."""
    box = np.array([[10.0, 10.0, 30.0, 30.0]], dtype=np.float32)
    one, none = np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    truths = [FrameTruth(drone, f, box, one) for f in range(0, 16, 4)]
    truths += [FrameTruth(confuser, f, np.zeros((0, 4), np.float32), none) for f in (0, 4)]
    predictions = [FramePredictions(drone, f, box, np.array([0.8]), one) for f in range(0, 16, 4)]
    predictions += [FramePredictions(confuser, f, box + 100, np.array([0.9]), one) for f in (0, 4)]
    return write_predictions_file(path, truths, predictions, {drone: 30.0, confuser: 30.0})


def test_a_row_holds_the_scores_of_its_predictions(protocol, tmp_path: Path) -> None:
    path = predictions_file(tmp_path / "p.json", *video_names("val"))
    protocol.main(["score", "mine", str(path), "--split", "val", "--budget", "60 min", "--results", str(tmp_path)])
    row = json.loads((tmp_path / "val" / "mine.json").read_text())
    assert row["split"] == "val" and row["budget"] == "60 min"
    assert row["every"] == 4  # the spacing of the file's frames (0, 4, 8, 12), not the --every filter
    assert row["scored_frames"] == 6 and row["targets"] == 4
    assert row["recall"] == pytest.approx(1.0)
    assert row["fppi_confusers"] == pytest.approx(1.0)  # one detection >= 0.25 on each confuser frame
    assert row["ap50_coco"] < 1.0  # the false alarms outrank every true detection
    assert not (tmp_path / "test_looks.csv").exists()  # val is not logged


def test_every_scoring_of_the_test_split_is_counted(protocol, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    path = predictions_file(tmp_path / "p.json", *video_names("test"))
    for name in ("a", "b", "a"):
        protocol.main(["score", name, str(path), "--split", "test", "--results", str(tmp_path)])
    assert "scored 3 time(s)" in capsys.readouterr().out
    assert protocol.test_looks(tmp_path, "test") == 3 and protocol.test_looks(tmp_path, "val") == 0
    protocol.main(["table", "--split", "test", "--results", str(tmp_path)])
    table = capsys.readouterr().out
    assert "| a |" in table and "| b |" in table and "test scored 3 time(s)" in table


def test_predictions_of_another_split_are_refused(protocol, tmp_path: Path) -> None:
    path = predictions_file(tmp_path / "p.json", *video_names("val"))
    with pytest.raises(SystemExit, match="outside split 'test'"):
        protocol.main(["score", "mine", str(path), "--split", "test", "--results", str(tmp_path)])
    assert not (tmp_path / "test_looks.csv").exists()


def test_every_k_keeps_the_multiples_and_shift_groups_the_thermal_polarity(protocol, tmp_path: Path) -> None:
    drone, confuser = video_names("val")
    path = predictions_file(tmp_path / "p.json", drone, confuser)
    shift = tmp_path / "shift.json"
    shift.write_text(json.dumps({"videos": {drone: {"invert": True}, confuser: {"invert": False}}}))
    protocol.main(["score", "mine", str(path), "--split", "camera-shift-val", "--every", "8", "--shift", str(shift),
                   "--results", str(tmp_path)])
    row = json.loads((tmp_path / "camera-shift-val" / "mine.json").read_text())
    assert row["every"] == 8 and row["scored_frames"] == 3 and row["targets"] == 2  # frames 0 and 8; confuser 0
    assert set(row["ap50_by_shift"]) == {"ir", "ir-inverted"}  # both are thermal videos
    assert row["ap50_by_shift"]["ir-inverted"] == pytest.approx(1.0)  # its own frames: no false alarm
    assert row["ap50_by_shift"]["ir"] is None  # a confuser video alone holds no target
    box, one = np.array([[10.0, 10.0, 30.0, 30.0]], dtype=np.float32), np.zeros(1, dtype=np.int64)
    odd = write_predictions_file(tmp_path / "odd.json", [FrameTruth(drone, 5, box, one)],
                                 [FramePredictions(drone, 5, box, np.array([0.8]), one)], {drone: 30.0})
    with pytest.raises(SystemExit, match="no scored frame is a multiple of --every 2"):
        protocol.main(["score", "mine", str(odd), "--split", "val", "--every", "2", "--results", str(tmp_path)])


def test_a_high_resolution_row_scores_each_camera_at_the_default_threshold(protocol, tmp_path: Path,
                                                                          capsys: pytest.CaptureFixture[str]) -> None:
    names = [Path(v).with_suffix("").as_posix() for v in yaml.safe_load(DATA.read_text())["val"]]
    ir, visible = [n for n in names if n.startswith("ir/")][:2], [n for n in names if n.startswith("visible/")][:2]
    mosaics = {"split": "val", "mosaics": {"mosaic-a": {"tiles": ir}, "mosaic-b": {"tiles": visible}}}
    (tmp_path / "mosaics.json").write_text(json.dumps(mosaics))
    box, one = np.array([[10.0, 10.0, 30.0, 30.0]], dtype=np.float32), np.zeros(1, dtype=np.int64)
    truths = [FrameTruth(m, f, box, one) for m in ("mosaic-a", "mosaic-b") for f in (0, 4)]
    found = [FramePredictions("mosaic-a", f, box, np.array([0.8]), one) for f in (0, 4)]  # thermal: both found
    low = [FramePredictions("mosaic-b", f, box, np.array([0.1]), one) for f in (0, 4)]  # visible: below 0.25
    path = write_predictions_file(tmp_path / "p.json", truths, found + low, {})
    (tmp_path / "metrics.json").write_text(json.dumps({"fps": 1.5, "fps_processed": 2.0, "ran": "backend torch"}))
    argv = ["score", "mine", str(path), "--split", "high-resolution-val", "--results", str(tmp_path)]
    with pytest.raises(SystemExit, match="needs --mosaics"):
        protocol.main(argv)
    protocol.main([*argv, "--mosaics", str(tmp_path / "mosaics.json"), "--timing", str(tmp_path / "metrics.json")])
    row = json.loads((tmp_path / "high-resolution-val" / "mine.json").read_text())
    assert row["by_camera"]["ir"]["recall_at_default"] == pytest.approx(1.0)
    assert row["by_camera"]["visible"]["recall_at_default"] == 0.0 and row["by_camera"]["visible"]["ap50_coco"] > 0.9
    assert row["recall_at_default"] == pytest.approx(0.5) and row["frames_per_second"] == 2.0
    assert "| mine |" in capsys.readouterr().out
    mosaics["split"] = "test"
    (tmp_path / "mosaics.json").write_text(json.dumps(mosaics))
    with pytest.raises(SystemExit, match="not built from split 'val'"):
        protocol.main([*argv, "--mosaics", str(tmp_path / "mosaics.json")])
