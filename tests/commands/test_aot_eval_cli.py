"""`transvisdrone aot-eval`: exit codes, the printed table and the JSON report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from transvisdrone.cli import main


def _write_files(folder: Path) -> tuple[Path, Path]:
    """One flight, 40 frames of one planned airplane closing from 500 m (5 m a frame) and a bird;
    detections on the airplane at every frame (track 1), on the bird at frame 0 and one false
    positive at frame 3 (track 2, score 0.4)."""
    entities = []
    for f in range(40):
        base = {"time": f * 100_000_000, "flight_id": "f1", "img_name": f"f1_{f:04d}.png"}
        entities.append({**base, "id": "Airplane1", "bb": [100, 100, 30, 30],
                         "blob": {"frame": f, "range_distance_m": 500 - 5 * f},
                         "labels": {"is_above_horizon": -1}})
        entities.append({**base, "id": "Bird1", "bb": [600, 600, 12, 12],
                         "blob": {"frame": f, "range_distance_m": None}, "labels": {"is_above_horizon": 1}})
    gt = {"metadata": {}, "samples": {"f1": {"metadata": {"fps": 10}, "entities": entities}}}
    res = [{"img_name": f"f1_{f:04d}.png",
            "detections": [{"n": 0, "x": 115, "y": 115, "w": 30, "h": 30, "s": 0.9, "track_id": 1}]
            + ([{"n": 1, "x": 606, "y": 606, "w": 12, "h": 12, "s": 0.8, "track_id": 3}] if f == 0 else [])
            + ([{"n": 1, "x": 1500, "y": 900, "w": 20, "h": 20, "s": 0.4, "track_id": 2}] if f == 3 else [])}
           for f in range(40)]
    gt_path, res_path = folder / "groundtruth.json", folder / "results.json"
    gt_path.write_text(json.dumps(gt))
    res_path.write_text(json.dumps(res))
    return gt_path, res_path


def test_aot_eval_prints_table_and_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    gt_path, res_path = _write_files(tmp_path)
    out = tmp_path / "report" / "aot.json"
    assert main(["aot-eval", "--gt", str(gt_path), "--results", str(res_path), "--json-out", str(out)]) == 0
    printed = capsys.readouterr().out
    # the frame-3 box is the one false positive: the box on the bird is none
    assert "FPPI  0.025000  (1 false positives / 40 images)" in printed
    assert "HFAR  30.000 per flight hour" in printed  # 1 track / (1 flight x 2 min = 1/30 h)
    assert "AFDR  1.000  (40 / 40 planned objects within 500 m)" in printed
    assert "below horizon" in printed and "1 = 1.000" in printed
    report = json.loads(out.read_text())
    assert (report["edr"], report["encounters"], report["false_positives"]) == (1.0, 1, 1)
    assert report["encounter_list"][0]["detection_frame"] == 29


def test_aot_eval_min_score_and_track_len(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    gt_path, res_path = _write_files(tmp_path)
    out = tmp_path / "aot.json"
    args = ["aot-eval", "--gt", str(gt_path), "--results", str(res_path), "--json-out", str(out)]
    assert main([*args, "--min-score", "0.5", "--min-track-len", "10"]) == 0
    report = json.loads(out.read_text())
    # score >= 0.5 drops the false positive; track 1 kept from frame 9 on (31 rows), the bird's track 3 never
    assert (report["false_positives"], report["detections"], report["fppi"]) == (0, 31, 0.0)
    # the first full window (row 29) holds 21 hits >= 15, latency 29 < 30
    assert report["edr"] == 1.0
    assert "min score 0.5, min track length 10" in capsys.readouterr().out


def test_aot_eval_bad_input_exits_2_naming_the_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    gt_path, res_path = _write_files(tmp_path)
    assert main(["aot-eval", "--gt", str(tmp_path / "absent.json"), "--results", str(res_path)]) == 2
    assert "absent.json: no such ground-truth file" in capsys.readouterr().err
    res_path.write_text('[{"img_name": "f1_0000.png", "detections": [}]')
    assert main(["aot-eval", "--gt", str(gt_path), "--results", str(res_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("transvisdrone aot-eval: error: ") and "results.json: not valid JSON (line 1" in err
    res_path.write_text('[{"img_name": "other.png", "detections": []}]')
    assert main(["aot-eval", "--gt", str(gt_path), "--results", str(res_path)]) == 2
    assert "'other.png' is not in the ground truth" in capsys.readouterr().err
    res_path.write_text("[]")
    with pytest.raises(SystemExit) as exit_info:
        main(["aot-eval", "--gt", str(gt_path), "--results", str(res_path), "--min-track-len", "-1"])
    assert exit_info.value.code == 2 and "--min-track-len: must be an integer >= 0" in capsys.readouterr().err


def test_aot_eval_requires_its_files(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["aot-eval", "--gt", "groundtruth.json"])
    assert exit_info.value.code == 2 and "--results" in capsys.readouterr().err
