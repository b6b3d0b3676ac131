"""`transvisdrone detect`: every output format, annotated video, tracking, and bad input."""

import csv
import json

import cv2
import numpy as np
import pytest
import torch

from transvisdrone.airborne.io import parse_groundtruth, parse_results
from transvisdrone.api import Detector
from transvisdrone.cli import main
from transvisdrone.config import ModelConfig

FRAMES = 8


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """(weights path, video path, the decoded frames) of a tiny model and an 8-frame 128x96 clip."""
    root = tmp_path_factory.mktemp("detect")
    torch.manual_seed(0)
    detector = Detector.from_config(ModelConfig.preset("n", num_frames=3, width_multiple=0.125))
    with torch.no_grad():  # a few confident detections per frame, far from the threshold
        for conv in detector.model.head.m:
            conv.weight.mul_(30)
    weights = root / "tiny.safetensors"
    detector.save(weights)
    video = root / "clip.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (128, 96))
    rng = np.random.default_rng(0)
    for _ in range(FRAMES):
        writer.write(rng.integers(0, 255, (96, 128, 3), dtype=np.uint8))
    writer.release()
    cap = cv2.VideoCapture(str(video))
    decoded = [cap.read()[1] for _ in range(FRAMES)]
    cap.release()
    return weights, video, decoded


def detect(setup, tmp_path, *extra: str) -> int:
    weights, video, _ = setup
    return main(["detect", str(video), "--weights", str(weights), "--img", "128", "--conf", "0.25",
                 "--out", str(tmp_path), "--no-progress", *extra])


def test_jsonl_equals_the_python_api(setup, tmp_path, capsys):
    assert detect(setup, tmp_path) == 0
    assert f"{FRAMES} frames" in capsys.readouterr().out
    lines = [json.loads(line) for line in (tmp_path / "clip.jsonl").read_text().splitlines()]
    assert [e["frame"] for e in lines] == list(range(FRAMES)) and "track_ids" not in lines[0]
    expected = Detector.from_weights(setup[0]).predict(setup[2], img_size=128, conf=0.25)
    for entry, det in zip(lines, expected, strict=True):
        assert len(entry["scores"]) == len(det) > 0
        np.testing.assert_allclose(sorted(entry["scores"]), sorted(det.scores), atol=1e-4)


def test_csv_and_mot_rows(setup, tmp_path):
    assert detect(setup, tmp_path, "--format", "csv", "--track") == 0
    rows = list(csv.DictReader((tmp_path / "clip.csv").open()))
    assert rows and set(rows[0]) == {"frame", "name", "x1", "y1", "x2", "y2", "score", "class", "class_name",
                                     "track_id"}
    assert rows[0]["class_name"] == "drone" and float(rows[0]["x2"]) >= float(rows[0]["x1"])
    assert detect(setup, tmp_path, "--format", "mot") == 0
    mot = [line.split(",") for line in (tmp_path / "clip.txt").read_text().splitlines()]
    assert {int(r[0]) for r in mot} <= set(range(1, FRAMES + 1)) and all(len(r) == 10 and r[1] == "-1" for r in mot)


def test_tracking_with_camera_motion_writes_the_same_rows_with_track_ids(setup, tmp_path):
    assert detect(setup, tmp_path / "plain", "--format", "csv", "--track") == 0
    assert detect(setup, tmp_path / "moving", "--format", "csv", "--track", "--camera-motion") == 0
    plain = list(csv.DictReader((tmp_path / "plain" / "clip.csv").open()))
    moving = list(csv.DictReader((tmp_path / "moving" / "clip.csv").open()))
    assert moving and all(row["track_id"] for row in moving)
    # the same detections (compensation moves predicted tracks, not boxes); only the ids may differ
    assert [(r["frame"], r["x1"], r["score"]) for r in moving] == [(r["frame"], r["x1"], r["score"]) for r in plain]


def test_aot_results_read_back_with_the_aot_reader(setup, tmp_path):
    assert detect(setup, tmp_path, "--format", "aot", "--track") == 0
    results = json.loads((tmp_path / "clip.json").read_text())
    assert [r["img_name"] for r in results] == [f"clip_{i:06d}" for i in range(FRAMES)]
    truth = parse_groundtruth({"samples": {"clip": {"entities": [
        {"img_name": r["img_name"], "blob": {"frame": i}} for i, r in enumerate(results)]}}})
    parsed = parse_results(results, truth)
    assert len(parsed.score) == sum(len(r["detections"]) for r in results) > 0


def test_tracking_adds_ids_and_the_video_is_written(setup, tmp_path):
    assert detect(setup, tmp_path, "--track", "--save-video") == 0
    lines = [json.loads(line) for line in (tmp_path / "clip.jsonl").read_text().splitlines()]
    assert all(len(e["track_ids"]) == len(e["scores"]) for e in lines)
    assert any(i > 0 for e in lines for i in e["track_ids"])
    cap = cv2.VideoCapture(str(tmp_path / "clip.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == FRAMES and cap.read()[1].shape == (96, 128, 3)
    cap.release()


def test_tracking_writes_only_detections_at_or_above_conf(shared_data, tmp_path, capsys):
    """On this real video the shipped detector's track dips below 0.25 in frames 24 and 26 (ByteTrack continues it
    with those low-score detections): they are written only when asked for, and the track keeps its id."""
    video = shared_data / "svanstrom" / "ir" / "IR_DRONE_004.mp4"
    if not video.exists():
        pytest.skip(f"real data not found: {video}")

    def frames(folder, *extra):
        assert main(["detect", str(video), "--track", "--max-frames", "30", "--out", str(folder), "--no-progress",
                     *extra]) == 0
        return [json.loads(line) for line in (folder / "IR_DRONE_004.jsonl").read_text().splitlines()]

    default = frames(tmp_path / "default")
    assert "detections scored >= 0.25:" in capsys.readouterr().out
    assert min(s for e in default for s in e["scores"]) >= 0.25
    low = frames(tmp_path / "low", "--track-low-conf", "0.1")
    assert "detections scored >= 0.1:" in capsys.readouterr().out
    dips = [e for e in low if any(s < 0.25 for s in e["scores"])]
    assert dips and min(s for e in low for s in e["scores"]) >= 0.1
    dip_ids = {i for e in dips for i in e["track_ids"]}
    later = {i for e in default if e["frame"] > max(e["frame"] for e in dips) for i in e["track_ids"]}
    assert dip_ids and dip_ids <= later  # the track that dipped goes on with the same id
    assert [e["scores"] for e in default] == [[s for s in e["scores"] if s >= 0.25] for e in low]


def test_track_low_conf_needs_track_and_at_most_conf(setup, tmp_path, capsys):
    assert detect(setup, tmp_path, "--track-low-conf", "0.1") == 2
    assert "--track-low-conf needs --track" in capsys.readouterr().err
    assert detect(setup, tmp_path, "--track", "--track-low-conf", "0.3") == 2
    assert "--track-low-conf 0.3 must be at most --conf 0.25" in capsys.readouterr().err


def test_frame_folder_and_max_frames(setup, tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, frame in enumerate(setup[2]):
        cv2.imwrite(str(folder / f"{i:04d}.png"), frame)
    weights = setup[0]
    assert main(["detect", str(folder), "--weights", str(weights), "--img", "128", "--out", str(tmp_path / "o"),
                 "--max-frames", "5", "--no-progress"]) == 0
    names = [json.loads(line)["name"] for line in (tmp_path / "o" / "frames.jsonl").read_text().splitlines()]
    assert names == [f"{i:04d}.png" for i in range(5)]


def engine_arguments(monkeypatch) -> list[dict]:
    """The keyword arguments of every `StreamingDetector` built from now on (the engine still runs)."""
    from transvisdrone.stream.engine import StreamingDetector

    seen = []
    original = StreamingDetector.__init__

    def spy(self, backend, *args, **kwargs):
        seen.append(kwargs)
        original(self, backend, *args, **kwargs)

    monkeypatch.setattr(StreamingDetector, "__init__", spy)
    return seen


def test_weights_default_to_the_shipped_ones_at_their_trained_size(setup, tmp_path, monkeypatch):
    from transvisdrone.weights.format import inference_setup, shipped_weights

    engines = engine_arguments(monkeypatch)
    assert main(["detect", str(setup[1]), "--out", str(tmp_path), "--max-frames", "3", "--no-progress"]) == 0
    assert [e["img_size"] for e in engines] == [inference_setup(shipped_weights()).img_size] == [320]
    assert len((tmp_path / "clip.jsonl").read_text().splitlines()) == 3


def test_missing_source_and_weights_fail_with_a_message(setup, tmp_path, capsys):
    assert main(["detect", str(tmp_path / "none.mp4"), "--weights", str(setup[0])]) == 2
    assert "none.mp4" in capsys.readouterr().err
    assert main(["detect", str(setup[1]), "--weights", str(tmp_path / "none.safetensors")]) == 2
    assert "none.safetensors" in capsys.readouterr().err


def test_classes_option_by_name_and_unknown_class(setup, tmp_path, capsys):
    assert detect(setup, tmp_path, "--classes", "drone") == 0  # the tiny model's one class
    assert all(json.loads(line)["scores"] for line in (tmp_path / "clip.jsonl").read_text().splitlines())
    assert detect(setup, tmp_path, "--classes", "bird") == 2
    assert "class 'bird' is not one of the model's classes ['drone']" in capsys.readouterr().err


def test_augment_equals_the_python_api_and_is_refused_with_onnxruntime(setup, tmp_path, capsys):
    assert detect(setup, tmp_path, "--augment") == 0
    lines = [json.loads(line) for line in (tmp_path / "clip.jsonl").read_text().splitlines()]
    expected = Detector.from_weights(setup[0]).predict(setup[2], img_size=128, conf=0.25, augment=True)
    for entry, det in zip(lines, expected, strict=True):
        assert len(entry["scores"]) == len(det) > 0
        np.testing.assert_allclose(sorted(entry["scores"]), sorted(det.scores), atol=1e-4)
    assert detect(setup, tmp_path, "--augment", "--backend", "onnxruntime") == 2
    assert "--augment runs on --backend torch only" in capsys.readouterr().err


def test_weights_trained_on_native_windows_run_at_each_frames_own_size(setup, tmp_path, monkeypatch):
    from safetensors.torch import load_file, save_file

    from transvisdrone.stream.engine import StreamingDetector
    from transvisdrone.weights.format import inference_setup, read_metadata
    from transvisdrone.weights.setup import InferenceSetup

    weights, video, frames = setup
    native = tmp_path / "native.safetensors"
    save_file(load_file(str(weights)), str(native), metadata={**read_metadata(weights),
                                                              **InferenceSetup(64, True).to_metadata()})
    assert inference_setup(native).input_size() is None and inference_setup(weights).input_size() == 640
    inputs = []
    original = StreamingDetector._letterbox

    def spy(self, stream, frame):
        box = original(self, stream, frame)
        inputs.append(box.input_size)
        return box

    monkeypatch.setattr(StreamingDetector, "_letterbox", spy)
    assert main(["detect", str(video), "--weights", str(native), "--out", str(tmp_path / "a"), "--max-frames", "2",
                 "--no-progress"]) == 0
    assert set(inputs) == {(96, 128)}  # the 128x96 frames as they are, not the trained 64 px
    inputs.clear()
    assert main(["detect", str(video), "--weights", str(native), "--img", "64", "--out", str(tmp_path / "b"),
                 "--max-frames", "2", "--no-progress"]) == 0
    assert set(inputs) == {(64, 64)}  # 64x48, padded to the stride
    detector = Detector.from_weights(native)
    assert len(detector.predict(frames[:2], img_size=None)) == 2


def test_the_shipped_weights_run_with_the_shipped_verifier_and_other_weights_without(setup, tmp_path, monkeypatch,
                                                                                      capsys):
    from transvisdrone.models.verifier import ClipVerifier, VerifierConfig
    from transvisdrone.weights.verifier_file import save_verifier

    engines = engine_arguments(monkeypatch)
    assert main(["detect", str(setup[1]), "--out", str(tmp_path), "--max-frames", "2", "--no-progress"]) == 0
    assert main(["detect", str(setup[1]), "--out", str(tmp_path), "--max-frames", "2", "--no-progress",
                 "--no-verifier"]) == 0
    assert detect(setup, tmp_path) == 0
    own = tmp_path / "verifier.safetensors"
    save_verifier(ClipVerifier(VerifierConfig(num_frames=3, width=8)), own)
    assert detect(setup, tmp_path, "--verifier", str(own)) == 0
    verifiers = [e["verifier"] for e in engines]
    assert [type(v).__name__ for v in verifiers] == ["ClipVerifier", "NoneType", "NoneType", "ClipVerifier"]
    assert verifiers[0].cfg.num_frames == 5 and verifiers[3].cfg.width == 8
    assert detect(setup, tmp_path, "--verifier", str(own), "--no-verifier") == 2
    assert "contradict" in capsys.readouterr().err
    assert detect(setup, tmp_path, "--verifier", str(setup[0])) == 2
    assert "not a transvisdrone verifier" in capsys.readouterr().err
