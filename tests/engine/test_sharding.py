"""Videos shared out over torchrun's processes: balanced assignment, per-video parts, resuming, and
`val`, `verifier harvest` and `detect` under two gloo processes equal to one process."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.data.synthetic import SynthConfig, write_synthetic
from transvisdrone.engine import shared_runs
from transvisdrone.engine.sharding import PartFolder, assign_videos, parts_folder, run_key
from transvisdrone.engine.verifier_training import load_crops
from transvisdrone.models import build_model
from transvisdrone.weights.format import save_weights

TIMING = ("fps", "fps_processed", "seconds")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Data YAML of 5 synthetic videos of 16 frames (train: 3 of them)."""
    return write_synthetic(tmp_path_factory.mktemp("synth"), SynthConfig(videos=5, frames=16, size=(128, 96), seed=3))


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny T = 3 model with its head scaled: a few detections per frame, scores far apart."""
    torch.manual_seed(0)
    model = build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125)).eval()
    with torch.no_grad():
        for conv in model.head.m:
            conv.weight.mul_(30)
    path = tmp_path_factory.mktemp("weights") / "tiny.safetensors"
    save_weights(model, path)
    return path


@pytest.fixture
def one_thread() -> Iterator[None]:
    """The in-process runs at one thread, as each torchrun process (`--threads 1`), restored after."""
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def _val_args(data: Path, weights: Path, out: Path) -> list[str]:
    return ["val", "--weights", str(weights), "--data", str(data), "--split", "train", "--img", "128", "--every", "3",
            "--no-cache", "--no-progress", "--no-verifier", "--threads", "1", "--out", str(out)]


def _torchrun(argv: list[str], processes: int = 2) -> subprocess.CompletedProcess:
    launcher = [sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={processes}",
                f"--master_port={_free_port()}", "-m", "transvisdrone"]
    result = subprocess.run([*launcher, *argv], capture_output=True, text=True, timeout=600,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    return result


def _metrics(folder: Path) -> dict:
    report = json.loads((folder / "metrics.json").read_text())
    return {k: v for k, v in report.items() if k not in TIMING}


def test_assignment_is_balanced_longest_first_and_deterministic() -> None:
    assert assign_videos([10, 9, 8, 1], 2) == [[0, 3], [1, 2]]  # 10 + 1 against 9 + 8
    counts = [300, 120, 450, 90, 300, 60, 210]
    shares = assign_videos(counts, 3)
    assert sorted(i for share in shares for i in share) == list(range(len(counts)))
    assert max(sum(counts[i] for i in s) for s in shares) - min(sum(counts[i] for i in s) for s in shares) <= 90
    assert shares == assign_videos(counts, 3) and all(share == sorted(share) for share in shares)
    assert assign_videos([5, 5], 3) == [[0], [1], []]
    with pytest.raises(ValueError, match="world_size"):
        assign_videos([1], 0)


def test_a_part_is_done_only_with_its_run_key_and_video(tmp_path: Path) -> None:
    weights = tmp_path / "w.safetensors"
    weights.write_bytes(b"1")
    key = run_key({"weights": weights, "every": 4, "no_progress": True, "func": print})
    assert key == run_key({"weights": weights, "every": 4, "no_progress": False, "device": "cuda:1"})
    assert key != run_key({"weights": weights, "every": 8})
    parts = PartFolder(parts_folder(tmp_path / "run"), key)
    assert parts.folder == tmp_path / "run" / ".parts"
    assert parts_folder(tmp_path / "crops.npz", is_file=True) == tmp_path / ".crops.npz.parts"
    assert parts.record(0, "a") is None
    parts.finish(0, "a", {"n": 1})
    assert parts.record(0, "a") == {"n": 1}
    assert parts.record(0, "b") is None  # another video at that index
    assert PartFolder(parts.folder, run_key({"weights": weights, "every": 8})).record(0, "a") is None
    weights.write_bytes(b"22")  # weights rewritten in place: another run
    assert PartFolder(parts.folder, run_key({"weights": weights, "every": 4})).record(0, "a") is None
    parts.path(1).write_text("{\"format\": ")  # a marker cut short
    assert parts.record(1, "a") is None


def test_a_rerun_after_a_lost_process_redoes_only_the_unfinished_videos(data: Path, weights: Path, tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch,
                                                                         one_thread: None) -> None:
    assert main(_val_args(data, weights, tmp_path / "single")) == 0
    evaluate_videos, done = shared_runs.evaluate_videos, []

    def lost_after_one(detector, videos, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        if done:
            raise RuntimeError("process lost")
        done.append(videos[0].name)
        return evaluate_videos(detector, videos, *args, **kwargs)

    for key, value in {"RANK": "0", "LOCAL_RANK": "0", "WORLD_SIZE": "1", "MASTER_ADDR": "127.0.0.1"}.items():
        monkeypatch.setenv(key, value)
    monkeypatch.setenv("MASTER_PORT", str(_free_port()))
    monkeypatch.setattr(shared_runs, "evaluate_videos", lost_after_one)
    with pytest.raises(RuntimeError, match="process lost"):
        main(_val_args(data, weights, tmp_path / "shared"))
    assert [p.name for p in (tmp_path / "shared" / ".parts").glob("*.json")] == ["00000.json"]

    def counted(detector, videos, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        done.append(videos[0].name)
        return evaluate_videos(detector, videos, *args, **kwargs)

    monkeypatch.setenv("MASTER_PORT", str(_free_port()))
    monkeypatch.setattr(shared_runs, "evaluate_videos", counted)
    assert main(_val_args(data, weights, tmp_path / "shared")) == 0
    assert done == ["synth_000", "synth_001", "synth_002"]  # video 0 once, before the loss
    assert not (tmp_path / "shared" / ".parts").exists()
    shared, single = tmp_path / "shared", tmp_path / "single"
    assert (shared / "predictions.json").read_bytes() == (single / "predictions.json").read_bytes()
    assert _metrics(shared) == _metrics(single)


def test_val_and_harvest_over_two_processes_equal_one(data: Path, weights: Path, tmp_path: Path,
                                                      one_thread: None) -> None:
    assert main(_val_args(data, weights, tmp_path / "one")) == 0
    result = _torchrun(_val_args(data, weights, tmp_path / "two"))
    assert "rank 1/2: 1 videos, 0 done earlier" in result.stderr and "rank 0/2: 2 videos" in result.stderr
    one, two = tmp_path / "one", tmp_path / "two"
    assert sorted(p.name for p in two.iterdir()) == sorted(p.name for p in one.iterdir())
    assert (two / "predictions.json").read_bytes() == (one / "predictions.json").read_bytes()
    assert _metrics(two) == _metrics(one) and _metrics(one)["frames"] > 0

    harvest = ["verifier", "harvest", "--weights", str(weights), "--data", str(data), "--every", "4", "--frames", "3",
               "--img", "128", "--no-progress", "--threads", "1", "--out"]
    assert main([*harvest, str(tmp_path / "one.npz")]) == 0
    _torchrun([*harvest, str(tmp_path / "two.npz")])
    single, double = load_crops(tmp_path / "one.npz"), load_crops(tmp_path / "two.npz")
    assert len(single.labels) > 0 and sorted(single.names) == ["synth_000", "synth_001", "synth_002"]
    for name in ("crops", "log_sides", "labels", "scores", "video", "names"):
        np.testing.assert_array_equal(getattr(double, name), getattr(single, name), err_msg=name)
    assert not (tmp_path / ".two.npz.parts").exists()


def test_detect_writes_one_output_per_video_of_a_glob_over_two_processes_as_one(
        data: Path, weights: Path, tmp_path: Path, one_thread: None) -> None:
    argv = ["detect", str(data.parent / "synth_00[0-2].mp4"), "--weights", str(weights), "--img", "128",
            "--conf", "0.05", "--track", "--no-progress", "--threads", "1", "--out"]
    assert main([*argv, str(tmp_path / "one")]) == 0
    _torchrun([*argv, str(tmp_path / "two")])
    names = sorted(p.name for p in (tmp_path / "one").iterdir())
    assert names == ["synth_000.jsonl", "synth_001.jsonl", "synth_002.jsonl"]
    assert sorted(p.name for p in (tmp_path / "two").iterdir()) == names
    for name in names:
        lines = (tmp_path / "one" / name).read_text().splitlines()
        assert len(lines) == 16 and (tmp_path / "two" / name).read_text().splitlines() == lines
