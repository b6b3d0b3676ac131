"""Synthetic drone videos, and the `synth` and `data check|show` commands."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from transvisdrone.cli import main
from transvisdrone.data.formats.dogfight import read_dogfight
from transvisdrone.data.synthetic import SynthConfig, SyntheticVideo, write_synthetic
from transvisdrone.errors import ConfigError


@pytest.mark.parametrize("difficulty", ["easy", "normal", "temporal"])
def test_boxes_sit_on_the_drones(difficulty: str) -> None:
    cfg = SynthConfig(videos=1, frames=40, size=(160, 128), seed=2, difficulty=difficulty)
    for index in range(3):
        video = SyntheticVideo(cfg, index)
        seen = 0
        for t in range(0, 40, 5):
            frame, boxes = video.render(t)
            background, none = video.render(t, with_drones=False)
            assert len(none) == 0 and 1 <= len(video.drones) <= 3
            changed = np.abs(frame.astype(int) - background.astype(int)).max(axis=2) > 4
            inside = np.zeros_like(changed)
            for x1, y1, x2, y2 in boxes.astype(int):
                assert 2 <= max(x2 - x1, y2 - y1) <= 60
                assert changed[y1:y2, x1:x2].any()  # each box covers drone pixels
                inside[max(y1 - 1, 0) : y2 + 1, max(x1 - 1, 0) : x2 + 1] = True  # soft 1 px rim allowed
            assert changed[~inside].sum() <= 0.1 * max(changed.sum(), 1)  # and drones lie inside boxes
            seen += len(boxes)
        assert seen > 0


def test_temporal_difficulty_drones_look_like_decoys() -> None:
    video = SyntheticVideo(SynthConfig(difficulty="temporal", size=(160, 128)), 0)
    frame, boxes = video.render(0)
    background, _ = video.render(0, with_drones=False)
    dark = (
        cv2.cvtColor(background, cv2.COLOR_BGR2GRAY).astype(int)
        < cv2.GaussianBlur(cv2.cvtColor(background, cv2.COLOR_BGR2GRAY), (9, 9), 0).astype(int) - 8
    )
    assert dark.sum() > 20 * max(1, len(boxes))  # many static specks besides the drones
    assert all(max(b[2] - b[0], b[3] - b[1]) <= 10 for b in boxes)


def test_deterministic_by_seed(tmp_path: Path) -> None:
    cfg = SynthConfig(videos=2, frames=10, size=(96, 64), seed=5)
    a, b = write_synthetic(tmp_path / "a", cfg), write_synthetic(tmp_path / "b", cfg)
    other = write_synthetic(tmp_path / "c", SynthConfig(videos=2, frames=10, size=(96, 64), seed=6))
    for name in ("synth_000.txt", "synth_001.txt", "synth_000.mp4"):
        assert (a.parent / name).read_bytes() == (b.parent / name).read_bytes()
    assert (a.parent / "synth_000.txt").read_text() != (other.parent / "synth_000.txt").read_text()
    assert a.read_text() == b.read_text()
    with pytest.raises(ConfigError, match="difficulty must be one of"):
        SynthConfig(difficulty="hard")


def test_synth_and_data_commands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, cache = tmp_path / "ds", str(tmp_path / "cache")
    assert main(["synth", str(out), "--videos", "5", "--frames", "12", "--size", "96x64", "--seed", "1"]) == 0
    assert "data YAML" in capsys.readouterr().out
    labels = read_dogfight(out / "synth_000.txt")
    assert (out / "synth_004.mp4").is_file() and len(labels.boxes) > 0
    assert main(["data", "check", str(out / "data.yaml"), "--json", "--cache-dir", cache]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["problems"] == [] and set(report["splits"]) == {"train", "val", "test"}
    train = report["splits"]["train"]
    assert train["videos"] == 3 and train["frames"] == 36
    assert train["labelled_frames"] <= 36 and train["boxes"] >= train["labelled_frames"]
    assert sum(train["box_sizes"].values()) == train["boxes"]
    assert main(["data", "check", str(out / "data.yaml"), "--cache-dir", cache]) == 0
    assert "16-32" in capsys.readouterr().out
    png = tmp_path / "frame.png"
    assert (
        main(
            [
                "data",
                "show",
                str(out / "data.yaml"),
                "--video",
                "synth_000",
                "--frame",
                "3",
                "--out",
                str(png),
                "--cache-dir",
                cache,
            ]
        )
        == 0
    )
    assert cv2.imread(str(png)).shape == (64, 96, 3)
    clip_png = tmp_path / "clip.png"
    assert (
        main(
            [
                "data",
                "show",
                str(out / "data.yaml"),
                "--video",
                "synth_000",
                "--frame",
                "3",
                "--clip",
                "--num-frames",
                "3",
                "--img-size",
                "64",
                "--out",
                str(clip_png),
                "--cache-dir",
                cache,
            ]
        )
        == 0
    )
    assert cv2.imread(str(clip_png)).shape == (64, 3 * 68, 3)


def test_data_command_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_synthetic(tmp_path, SynthConfig(videos=1, frames=6, size=(64, 48)))
    (tmp_path / "synth_000.txt").write_text("0,1,1,1,5,5\n9,1,1,1,5,5\n")
    cache = str(tmp_path / "cache")
    assert main(["data", "check", str(tmp_path / "data.yaml"), "--cache-dir", cache]) == 1
    assert "synth_000.txt:2: frame 9 is beyond the video (6 frames" in capsys.readouterr().out
    (tmp_path / "synth_000.txt").write_text("0,1,1,1,5,5\n")
    assert (
        main(
            [
                "data",
                "show",
                str(tmp_path / "data.yaml"),
                "--video",
                "nope",
                "--frame",
                "0",
                "--cache-dir",
                cache,
            ]
        )
        == 2
    )
    assert "no video 'nope'" in capsys.readouterr().err
    assert main(["data", "check", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml: file not found" in capsys.readouterr().err
