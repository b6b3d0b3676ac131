"""`detect` and `val` on a user's own input: options checked before any output, skipped and unreadable frames
named and counted, and a warning for frames far larger than the input."""

import json

import cv2
import numpy as np
import pytest
import torch

from transvisdrone.api import Detector
from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.errors import ConfigError


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """A tiny non-causal T = 3 model (as the shipped weights are non-causal)."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("weights") / "tiny.safetensors"
    Detector.from_config(ModelConfig.preset("n", num_frames=3, width_multiple=0.125)).save(path)
    return path


def test_cache_layers_with_non_causal_weights_stops_before_any_output(weights, tmp_path, capsys):
    video = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (64, 48))
    writer.write(np.zeros((48, 64, 3), np.uint8))
    writer.release()
    out = tmp_path / "out"
    assert main(["detect", str(video), "--weights", str(weights), "--cache-layers", "--out", str(out)]) == 2
    assert "needs a causal model" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ConfigError, match="needs a causal model"):  # the API checks when asked, not at frame 1
        Detector.from_weights(weights).stream([], cache_layers=True)


def _folder(tmp_path):
    """12 readable 64x48 frames (frame_9 a webp with a space in its name), a stray broken.png, a corrupt frame_13."""
    folder = tmp_path / "frames"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for i in range(13):
        if i != 12:
            name = "frame 9.webp" if i == 9 else f"frame_{i}.png"
            cv2.imwrite(str(folder / name), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    cv2.imwrite(str(folder / "broken.png"), np.zeros((48, 64, 3), np.uint8))
    (folder / "frame_13.png").write_bytes(b"\x89PNG truncated")
    return folder


def test_a_frame_folder_names_skipped_files_and_stops_or_skips_an_unreadable_frame(weights, tmp_path, capsys):
    folder = _folder(tmp_path)
    base = ["detect", str(folder), "--weights", str(weights), "--img", "64", "--no-progress"]
    assert main([*base, "--out", str(tmp_path / "stop")]) == 2
    captured = capsys.readouterr()
    assert "skipped 1 of 14 files: broken.png (no frame number in its name)" in captured.err
    assert "frame_13.png: cannot read image" in captured.err and "--on-bad-frame skip" in captured.err
    assert main([*base, "--out", str(tmp_path / "skip"), "--on-bad-frame", "skip"]) == 0
    captured = capsys.readouterr()
    assert "12 frames in" in captured.out and "1 unreadable skipped" in captured.out
    assert "WARNING skipped" in captured.err and "frame_13.png" in captured.err
    names = [json.loads(line)["name"] for line in (tmp_path / "skip" / "frames.jsonl").read_text().splitlines()]
    assert names == [f"frame_{i}.png" if i != 9 else "frame 9.webp" for i in range(12)]


def test_frames_far_larger_than_the_input_are_warned_about_once_unless_tiled(weights, tmp_path, capsys):
    folder = tmp_path / "big"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"{i}.png"), np.full((96, 160, 3), 90, np.uint8))
    base = ["detect", str(folder), "--weights", str(weights), "--no-progress", "--out", str(tmp_path / "o")]
    assert main([*base, "--img", "64"]) == 0
    err = capsys.readouterr().err
    assert err.count("WARNING big: 160x96 frames are shrunk 2.5x to the 64 px input") == 1 and "--img 160" in err
    assert main([*base, "--img", "96"]) == 0  # 1.7x: no warning
    assert "shrunk" not in capsys.readouterr().err
    assert main([*base, "--img", "64", "--tile-scale", "1"]) == 0  # tiled at their own scale: no warning
    captured = capsys.readouterr()
    assert "shrunk" not in captured.err and "tiles 3x2 at scale 1 (+ the whole frame)" in captured.out
    rows = [json.loads(line) for line in (tmp_path / "o" / "big.jsonl").read_text().splitlines()]
    assert len(rows) == 3


def test_val_warns_once_about_large_frames_and_says_how_it_ran(weights, synth_yaml, tmp_path, capsys):
    assert main(["val", "--weights", str(weights), "--data", str(synth_yaml), "--split", "val", "--img", "32",
                 "--every", "8", "--no-cache", "--out", str(tmp_path), "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert captured.err.count("frames are shrunk 4.0x to the 32 px input") == 1
    assert "ran: backend torch, input 32 px, no tiling, no verifier" in captured.out
    assert "ran" not in json.loads((tmp_path / "metrics.json").read_text())
