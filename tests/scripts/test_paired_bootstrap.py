"""benchmarks/paired_bootstrap.py: the paired bootstrap over videos of two predictions files."""

import json
from pathlib import Path

import numpy as np
import pytest
from test_protocol import predictions_file, video_names
from test_svanstrom_benchmark import load_script

from transvisdrone.metrics.frames import FramePredictions, FrameTruth
from transvisdrone.metrics.predictions_file import write_predictions_file

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bootstrap():
    return load_script(ROOT / "benchmarks" / "paired_bootstrap.py")


@pytest.fixture(scope="module")
def protocol():
    return load_script(ROOT / "benchmarks" / "protocol.py")


def two_drone_videos_file(path: Path, second_found: bool) -> Path:
    """Two drone videos of four frames each, the first found exactly; the second found only if
    `second_found` (else a box beside its drone); one confuser video with no detection."""
    box = np.array([[10.0, 10.0, 30.0, 30.0]], dtype=np.float32)
    one, none = np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    truths, predictions = [], []
    for video, found in (("ir/IR_DRONE_001", True), ("ir/IR_DRONE_002", second_found)):
        for f in range(0, 16, 4):
            truths.append(FrameTruth(video, f, box, one))
            predictions.append(FramePredictions(video, f, box if found else box + 50, np.array([0.8]), one))
    truths += [FrameTruth("ir/IR_BIRD_001", f, np.zeros((0, 4), np.float32), none) for f in (0, 4)]
    fps = {"ir/IR_DRONE_001": 30.0, "ir/IR_DRONE_002": 30.0, "ir/IR_BIRD_001": 30.0}
    return write_predictions_file(path, truths, predictions, fps)


def test_on_all_videos_it_gives_protocol_scores_and_a_file_against_itself_differs_by_nothing(
        bootstrap, protocol, tmp_path: Path) -> None:
    path = predictions_file(tmp_path / "p.json", *video_names("val"))
    protocol.main(["score", "mine", str(path), "--split", "val", "--results", str(tmp_path)])
    row = json.loads((tmp_path / "val" / "mine.json").read_text())
    bootstrap.main([str(path), str(path), "--draws", "50", "--out", str(tmp_path / "b.json")])
    result = json.loads((tmp_path / "b.json").read_text())
    assert result["ap50_coco"]["a"] == pytest.approx(row["ap50_coco"])
    assert result["fppi_confusers"]["a"] == pytest.approx(row["fppi_confusers"])
    for name in ("ap50_coco", "fppi_confusers"):
        assert result[name]["a_minus_b"] == 0.0 and result[name]["interval_95"] == [0.0, 0.0]


def test_the_interval_follows_which_videos_a_detector_wins(bootstrap, tmp_path: Path) -> None:
    better = two_drone_videos_file(tmp_path / "a.json", second_found=True)
    worse = two_drone_videos_file(tmp_path / "b.json", second_found=False)
    bootstrap.main([str(better), str(worse), "--draws", "400", "--out", str(tmp_path / "r.json")])
    ap = json.loads((tmp_path / "r.json").read_text())["ap50_coco"]
    assert ap["a"] == pytest.approx(1.0) and ap["b"] == pytest.approx(0.5, abs=0.02)
    # a draw of the first video twice ties them; any draw with the second puts a ahead
    assert ap["interval_95"][0] == pytest.approx(0.0) and ap["interval_95"][1] == pytest.approx(1.0, abs=0.02)
    assert 0.6 < ap["share_a_higher"] < 0.9  # 3 draws in 4 hold the second video


def test_files_of_different_frames_are_refused(bootstrap, tmp_path: Path) -> None:
    a = predictions_file(tmp_path / "a.json", *video_names("val"))
    b = two_drone_videos_file(tmp_path / "b.json", second_found=True)
    with pytest.raises(SystemExit, match="score different frames"):
        bootstrap.main([str(a), str(b), "--draws", "10"])
