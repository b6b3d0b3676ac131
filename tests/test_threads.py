"""The thread policy (`transvisdrone.threads`) and the commands' `--threads`."""

import os

import pytest
import torch

from transvisdrone import threads
from transvisdrone.cli import main


@pytest.fixture
def keep_threads():
    """Restore PyTorch's thread count after the test."""
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize(("cores", "expected"), [(1, 1), (2, 1), (3, 1), (4, 2), (8, 4), (16, 4), (64, 4)])
def test_streaming_takes_half_the_cores_at_most_4(cores, expected):
    assert threads.default_threads("stream", cores) == expected


def test_batched_work_keeps_pytorchs_default():
    assert threads.default_threads("batch", 16) is None
    with pytest.raises(ValueError, match="kind must be one of stream, batch"):
        threads.default_threads("video", 16)


def test_usable_cores_follow_the_affinity(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 2, 5}, raising=False)
    assert threads.usable_cores() == 3
    assert threads.default_threads("stream") == 1


def test_apply_threads_explicit_environment_default(monkeypatch, keep_threads):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    torch.set_num_threads(2)
    assert threads.apply_threads(None, "stream") == 2  # OMP_NUM_THREADS set: the count is left alone
    assert threads.apply_threads(1, "stream") == 1
    monkeypatch.delenv("OMP_NUM_THREADS")
    monkeypatch.setattr(threads, "usable_cores", lambda: 6)
    assert threads.apply_threads(None, "stream") == 3
    torch.set_num_threads(2)
    assert threads.apply_threads(None, "batch") == 2
    with pytest.raises(ValueError, match="threads must be >= 1"):
        threads.apply_threads(0, "stream")


def test_passive_wait_is_a_default_the_environment_overrides(monkeypatch):
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    threads.prefer_passive_wait()
    assert os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    threads.prefer_passive_wait()
    assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"


def test_demo_runs_on_the_threads_asked_for(tmp_path, monkeypatch, capsys, keep_threads):
    torch.set_num_threads(2)
    assert main(["demo", "--frames", "3", "--out", str(tmp_path / "a"), "--threads", "1"]) == 0
    assert torch.get_num_threads() == 1
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setattr(threads, "usable_cores", lambda: 4)
    assert main(["demo", "--frames", "3", "--out", str(tmp_path / "b")]) == 0
    assert torch.get_num_threads() == 2  # the streaming default: half of 4 cores


BAD = [["detect", "clip.mp4"], ["demo"], ["val"], ["train"], ["verifier", "harvest", "--data", "d.yaml"],
       ["verifier", "train", "crops.npz"]]


@pytest.mark.parametrize("argv", BAD, ids=[" ".join(a) for a in BAD])
@pytest.mark.parametrize("value", ["0", "-2", "two"])
def test_a_bad_thread_count_exits_2(argv, value, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--threads", value])
    assert exit_info.value.code == 2
    assert f"argument --threads: must be an integer >= 1, got {value if value != 'two' else repr(value)}" in (
        capsys.readouterr().err)
