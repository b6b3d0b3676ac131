"""CLI exit codes and output."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import transvisdrone
from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.models import build_model
from transvisdrone.weights.format import save_weights


def test_info_json_reports_yolov5l_parameter_count(capsys):
    assert main(["info", "--model", "l", "--frames", "1", "--img", "64", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["parameters"] == 46_138_294
    assert report["num_frames"] == 1 and report["scale"] == "l"
    assert report["gflops_per_frame"] > 0


def test_info_text_and_weights(tmp_path, capsys):
    path = tmp_path / "w.safetensors"
    save_weights(build_model(ModelConfig.preset("n", num_frames=3)), path)
    assert main(["info", "--weights", str(path), "--img", "64"]) == 0
    out = capsys.readouterr().out
    assert "TransVisDrone-n  T=3" in out and "parameters:" in out and "GFLOPs per frame at 64x64" in out
    assert "anchor-free" not in out
    save_weights(build_model(ModelConfig.preset("n", num_frames=1, width_multiple=0.125, head="anchor_free")), path)
    assert main(["info", "--weights", str(path), "--img", "64"]) == 0
    assert "T=1  classes=1  levels=3  anchor-free head" in capsys.readouterr().out


def test_gflops_grow_with_the_temporal_blocks(capsys):
    main(["info", "--model", "n", "--frames", "1", "--img", "128", "--json"])
    single = json.loads(capsys.readouterr().out)
    main(["info", "--model", "n", "--frames", "3", "--img", "128", "--json"])
    clip = json.loads(capsys.readouterr().out)
    assert clip["gflops_per_frame_by_part"]["temporal"] > 0 == single["gflops_per_frame_by_part"]["temporal"]
    assert abs(clip["gflops_per_frame_by_part"]["backbone_neck"] - single["gflops_per_frame"]
               + single["gflops_per_frame_by_part"]["head"]) < 1e-3


# Builds the parser and answers `--help` of the tool and of every command and action, in a fresh process;
# prints the heavy modules that imported.
_HELP_PROBE = textwrap.dedent("""
    import argparse, contextlib, io, sys
    from transvisdrone.cli import build_parser, main

    def leaves(parser, words):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        yield words
        for name, sub in (subs[0].choices.items() if subs else ()):
            yield from leaves(sub, [*words, name])

    for words in list(leaves(build_parser(), [])):
        with contextlib.redirect_stdout(io.StringIO()):
            try:
                main([*words, "--help"])
            except SystemExit:
                pass
    print(" ".join(m for m in ("torch", "torchvision", "cv2", "matplotlib", "scipy", "onnx", "onnxruntime")
                   if m in sys.modules))
""")


def test_help_imports_no_heavy_module():
    env = dict(os.environ, PYTHONPATH=str(Path(transvisdrone.__file__).parents[1]))
    probe = subprocess.run([sys.executable, "-c", _HELP_PROBE], env=env, capture_output=True, text=True, check=True)
    assert probe.stdout.strip() == "", f"--help imported {probe.stdout.strip()}"


def test_top_level_help_says_what_the_tool_does_and_lists_every_command(capsys):
    from transvisdrone.cli import COMMANDS

    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    out = capsys.readouterr().out
    assert exit_info.value.code == 0 and "Find drones in the video of a flying camera" in out
    assert "transvisdrone.commands" not in out and all(f"    {name}" in out for name in COMMANDS)


def test_errors_exit_2_with_one_line(tmp_path, capsys):
    assert main(["info", "--model", "q"]) == 2
    assert "error: model scale must be one of" in capsys.readouterr().err
    assert main(["info", "--weights", str(tmp_path / "none.safetensors")]) == 2
    assert "none.safetensors: weights file not found" in capsys.readouterr().err
    assert main([]) == 2


def test_demo_scores_the_shipped_detector_on_the_shipped_real_clips(tmp_path, capsys):
    import cv2
    import numpy as np

    from transvisdrone.demo import DEMO_CLIPS, demo_sources

    assert all(video.is_file() and labels.is_file() for video, labels in demo_sources())
    assert main(["demo", "--frames", "12", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "frames/s" in captured.out and "AP50" in captured.out and "all scored clips" in captured.out
    assert "frame/s" in captured.err  # the progress bar
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["frames"] == 24 and set(summary["clips"]) == set(DEMO_CLIPS)
    assert {name: clip["targets"] for name, clip in summary["clips"].items()} == {"IR_DRONE_011": 12,
                                                                                   "V_DRONE_011": 11}
    for name, clip in summary["clips"].items():
        assert clip["frames"] == 12 and 0.0 <= clip["ap50"] <= 1.0
        assert len((tmp_path / f"{name}.jsonl").read_text().splitlines()) == 12
        assert (tmp_path / f"{name}.mp4").stat().st_size > 0
    assert summary["clips"]["IR_DRONE_011"]["ap50"] > 0.5  # the thermal drone is found in its first frames
    sheet = cv2.imread(str(tmp_path / "contact_sheet.png"))
    assert sheet is not None and sheet.shape[1] == 4 * 320  # four frames of each clip side by side
    from transvisdrone.demo import LEGEND_HEIGHT, legend

    np.testing.assert_array_equal(sheet[-LEGEND_HEIGHT:], legend(sheet.shape[1]))  # the legend closes the sheet
    assert (legend(400) == 255).all(axis=2).any() and (legend(400)[..., 0] != legend(400)[..., 2]).any()
    assert summary["verifier"].endswith("transvisdrone-n-t5-svanstrom-verifier.safetensors")


def test_demo_on_a_video_runs_the_shipped_weights_with_their_verifier(tmp_path, capsys):
    import cv2
    import numpy as np

    from transvisdrone.weights.verifier_file import shipped_verifier

    video = tmp_path / "sky.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (160, 128))
    for _ in range(4):
        writer.write(np.full((128, 160, 3), 180, np.uint8))
    writer.release()
    assert main(["demo", "--source", str(video), "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["frames"] == 4 and summary["verifier"] == str(shipped_verifier())
    assert ("backend torch, input 320 px, tiling at each camera's trained scale (a larger frame: tiles + the whole "
            "frame), verifier transvisdrone-n-t5-svanstrom-verifier.safetensors") in capsys.readouterr().out
    assert main(["demo", "--source", str(video), "--out", str(tmp_path / "alone"), "--no-verifier"]) == 0
    assert json.loads((tmp_path / "alone" / "summary.json").read_text())["verifier"] is None
    assert "whole frame), no verifier" in capsys.readouterr().out
    assert main(["demo", "--source", str(video), "--out", str(tmp_path / "whole"), "--tile-scale", "off"]) == 0
    assert "no tiling, verifier" in capsys.readouterr().out


def test_shipped_weights_are_the_default():
    from transvisdrone.api import Detector
    from transvisdrone.weights.format import read_metadata, shipped_weights

    detector = Detector.shipped()
    assert detector.cfg.num_frames == 5 and detector.cfg.names == ["drone"]
    assert "Svanström" in read_metadata(shipped_weights())["trained_on"] and detector.setup.img_size == 320
    assert shipped_weights().stat().st_size <= 20 * 2**20
    assert detector.verifier is not None and detector.verifier.cfg.num_frames == 5  # the shipped verifier
    for same in (Detector.from_weights(), Detector.from_weights(shipped_weights())):  # one behaviour for every path
        assert same.setup == detector.setup and same.verifier is not None
    assert Detector.from_weights(shipped_weights(), verifier=False).verifier is None
