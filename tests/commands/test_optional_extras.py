"""Without an optional extra (export: onnx, onnxruntime; openvino) every command says how to install it instead
of a traceback."""

import sys

import pytest

from transvisdrone.bench.runner import BenchConfig, run_benchmark
from transvisdrone.cli import main

HINT = "pip install 'transvisdrone[export]'"
OPENVINO_HINT = "pip install 'transvisdrone[openvino]'"


@pytest.fixture
def no_onnxruntime(monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # `import onnxruntime` now raises ImportError


@pytest.fixture
def no_openvino(monkeypatch):
    monkeypatch.setitem(sys.modules, "openvino", None)


def test_benchmark_skips_the_onnxruntime_mode_with_a_note(no_onnxruntime):
    lines = []
    cfg = BenchConfig(scale="n", num_frames=2, img_size=64, repeats=1, frames=2, warmup=1, width_multiple=0.125,
                      modes=("yolov5", "onnxruntime"))
    report = run_benchmark(cfg, log=lines.append)
    assert list(report["modes"]) == ["yolov5"] and report["skipped"] == ["onnxruntime"]
    assert lines[0] == f"onnxruntime mode skipped: onnxruntime is not installed ({HINT})"


def test_benchmark_command_runs_to_its_table_without_onnxruntime(no_onnxruntime, capsys):
    assert main(["benchmark", "--model", "n", "--frames", "2", "--img", "64", "--repeats", "1", "--repeat-frames",
                 "2", "--warmup", "1", "--modes", "yolov5", "onnxruntime", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert f"onnxruntime mode skipped: onnxruntime is not installed ({HINT})" in captured.err
    assert "yolov5" in captured.out


def test_detect_on_the_onnxruntime_backend_says_how_to_install_it(no_onnxruntime, tmp_path, capsys):
    assert main(["detect", str(tmp_path / "clip.mp4"), "--backend", "onnxruntime", "--weights",
                 str(tmp_path / "model.onnx.json")]) == 2
    assert f"--backend onnxruntime needs onnxruntime: {HINT}" in capsys.readouterr().err


def test_export_without_onnx_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "onnx", None)
    assert main(["export", "--out", str(tmp_path)]) == 2
    assert HINT in capsys.readouterr().err


def test_detect_on_the_openvino_backend_says_how_to_install_it(no_openvino, tmp_path, capsys):
    assert main(["detect", str(tmp_path / "clip.mp4"), "--backend", "openvino", "--weights",
                 str(tmp_path / "model.onnx.json")]) == 2
    assert f"--backend openvino needs openvino: {OPENVINO_HINT}" in capsys.readouterr().err
    assert main(["detect", str(tmp_path / "clip.mp4"), "--backend", "openvino"]) == 2
    assert "--backend openvino needs --weights" in capsys.readouterr().err


def test_benchmark_skips_the_openvino_mode_with_a_note(no_openvino):
    lines = []
    cfg = BenchConfig(scale="n", num_frames=2, img_size=64, repeats=1, frames=2, warmup=1, width_multiple=0.125,
                      modes=("yolov5", "openvino"))
    report = run_benchmark(cfg, log=lines.append)
    assert list(report["modes"]) == ["yolov5"] and report["skipped"] == ["openvino"]
    assert lines[0] == f"openvino mode skipped: openvino is not installed ({OPENVINO_HINT})"
