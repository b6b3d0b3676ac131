"""benchmarks/gpu_check.py at smoke sizes on the CPU: every section runs and reports real numbers, a
comparison beyond its tolerance fails the run, and running out of time skips rather than passes."""

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from transvisdrone.inference.postprocess import Detections

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(scope="module")
def gpu_check():
    sys.path.insert(0, str(BENCHMARKS))
    import gpu_check as module

    yield module
    sys.path.remove(str(BENCHMARKS))


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """The smoke run as the device runs it, a process of its own (its compile and torchrun sections load native
    runtimes that should not share a process with the rest of the suite's)."""
    out = tmp_path_factory.mktemp("gpu_check")
    code = subprocess.run([sys.executable, str(BENCHMARKS / "gpu_check.py"), "--smoke", "--device", "cpu", "--out",
                           str(out)], check=False).returncode
    return code, json.loads((out / "gpu_check.json").read_text()), (out / "gpu_check.md").read_text()


def run(gpu_check, out: Path, *args: str) -> tuple[int, dict]:
    code = gpu_check.main(["--smoke", "--device", "cpu", "--out", str(out), *args])
    return code, json.loads((out / "gpu_check.json").read_text())


def test_smoke_run_passes_every_correctness_check_with_real_numbers(smoke):
    code, report, _ = smoke
    assert code == 0 and report["exit_status"] == 0 and report["failed"] == []
    correctness = {c["name"]: c for c in report["checks"] if c["section"] == "correctness"}
    assert len(correctness) == 12 and all(c["status"] == "pass" for c in correctness.values())
    for check in correctness.values():
        numbers = check["numbers"]
        if "matched" in numbers:  # detections were compared, and there were some
            assert numbers["matched"] > 0 and numbers["missing"] == numbers["extra"] == 0
            assert math.isfinite(numbers["score_max_abs"]) and math.isfinite(numbers["box_max_px"])
    assert correctness["shipped_clip_fp32_vs_cpu"]["numbers"]["raw_error"] == 0.0  # the CPU against itself
    for name in ("fp16", "bf16"):  # a real low-precision run: different numbers, within the tolerance
        numbers = correctness[f"shipped_clip_{name}_vs_fp32"]["numbers"]
        assert 0 < numbers["raw_error"] <= report["tolerances"][name]
    assert correctness["shipped_onnx_fp16_export"]["numbers"]["temporal_max_abs_vs_fp32"] > 0


def test_smoke_run_trains_runs_torchrun_and_times_every_mode(smoke):
    _, report, markdown = smoke
    checks = {(c["section"], c["name"]): c for c in report["checks"]}
    losses = checks["training", "train_losses_finite"]["numbers"]["losses"]
    assert len(losses) == 4 and all(math.isfinite(v) for v in losses)
    assert checks["training", "train_loss_falls"]["status"] == "pass"
    amp = checks["training", "train_amp_grad_scaler"]
    assert amp["status"] == "skipped" and "CUDA" in amp["reason"]
    ddp = checks["distributed", "torchrun_one_process"]
    assert ddp["status"] == "pass" and "backend gloo" in ddp["numbers"]["reported"]
    speed = [c for c in report["checks"] if c["section"] == "speed"]
    assert len(speed) == 2 and all(c["status"] == "measured" for c in speed)
    assert set(speed[0]["numbers"]["modes"]) == {"yolov5", "naive_sliding", "streaming", "streaming_causal_cached"}
    assert all(m["fps"] > 0 for c in speed for m in c["numbers"]["modes"].values())
    assert checks["compile", "n T=3 64px x1"]["numbers"]["fps"]["compiled"] > 0
    assert [g["status"] for g in report["goals"]] == ["not measured"] * 3  # the goals are for `l` on a GPU
    assert report["environment"]["torch"] == torch.__version__
    assert "| correctness | shipped_stream_fp16_vs_fp32 | pass |" in markdown
    assert "| n T=3 | 64 | 2 | streaming |" in markdown and "All correctness checks that ran passed." in markdown


def test_a_comparison_beyond_its_tolerance_fails_the_run(gpu_check, tmp_path):
    code, report = run(gpu_check, tmp_path, "--sections", "correctness", "--tol-bf16", "0")
    assert code == 1 and report["exit_status"] == 1
    assert set(report["failed"]) == {"correctness/shipped_clip_bf16_vs_fp32", "correctness/shipped_stream_bf16_vs_fp32"}
    assert "**2 correctness check(s) failed:**" in (tmp_path / "gpu_check.md").read_text()
    assert {c["section"] for c in report["checks"] if c["status"] == "skipped"} == {"training", "distributed", "speed",
                                                                                    "compile"}


def test_a_device_copy_that_computes_differently_is_caught(gpu_check, tmp_path, monkeypatch):
    from cuda_checks import correctness

    to_device = correctness.on_device

    def perturbed(model, device, dtype):
        copy = to_device(model, device, dtype)
        with torch.no_grad():
            copy.head.m[0].bias.add_(0.05)  # raw outputs move by 0.05: far beyond fp32's 1e-3
        return copy

    monkeypatch.setattr(correctness, "on_device", perturbed)
    code, report = run(gpu_check, tmp_path, "--sections", "correctness")
    status = {c["name"]: c for c in report["checks"]}
    assert code == 1
    assert status["shipped_clip_fp32_vs_cpu"]["status"] == status["fresh_n_clip_fp32_vs_cpu"]["status"] == "fail"
    assert status["shipped_clip_fp32_vs_cpu"]["numbers"]["raw_error"] > 1e-3
    assert status["shipped_clip_fp16_vs_fp32"]["status"] == "pass"  # both sides perturbed alike


def test_running_out_of_time_is_recorded_as_skipped_and_an_exception_as_a_failure(gpu_check):
    from cuda_checks.runner import Budget, Check, Recorder, run_section

    recorder = Recorder()

    def slow(rec):
        rec.add(Check("training", "first", "pass"))
        time.sleep(5)

    run_section("training", slow, recorder, Budget(0.3), need_s=0)
    assert [(c.name, c.status) for c in recorder.checks] == [("first", "pass"), ("rest", "skipped")]
    assert "ran out" in recorder.checks[1].reason and not recorder.failed()
    run_section("speed", slow, recorder, Budget(10), need_s=60)  # too little left: not started
    assert recorder.checks[-1].status == "skipped" and "needs about 60 s" in recorder.checks[-1].reason
    run_section("correctness", lambda rec: 1 / 0, recorder, Budget(10), need_s=0)
    assert recorder.failed() == [recorder.checks[-1]] and "ZeroDivisionError" in recorder.checks[-1].reason


def test_detections_are_matched_across_order_and_only_clear_ones_must_appear(gpu_check):
    from cuda_checks.compare import compare_detections, detections_agree

    boxes = np.array([[10, 10, 20, 20], [30, 30, 40, 40], [50, 50, 60, 60]], np.float32)
    ref = Detections(boxes, np.array([0.9, 0.5, 0.0105], np.float32), np.zeros(3, np.int64))
    order = [1, 0]  # the third, within the tolerance of the threshold, is dropped: allowed
    got = Detections(boxes[order] + 0.01, ref.scores[order], ref.classes[order])
    numbers = compare_detections([ref], [got], conf=0.01, tol=1e-3, img_size=64)
    assert numbers["matched"] == 2 and numbers["missing"] == 0
    assert numbers["box_max_px"] == pytest.approx(0.01, abs=1e-5)
    assert detections_agree(numbers, tol=1e-3, img_size=64)
    lost = Detections(boxes[:1], ref.scores[:1], ref.classes[:1])  # a clear detection is gone
    numbers = compare_detections([ref], [lost], conf=0.01, tol=1e-3, img_size=64)
    assert numbers["missing"] == 1 and not detections_agree(numbers, tol=1e-3, img_size=64)
