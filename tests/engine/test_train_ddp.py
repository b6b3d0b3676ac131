"""Two gloo processes under torchrun reach the weights of one process at the same global batch."""

import os
import socket
import subprocess
import sys

import torch

from transvisdrone.engine.checkpoint import load_checkpoint

CONFIG = """workers: 0
warmup_min_iters: 2
lr0: 0.003
nominal_batch: 4
freeze_norm: true
model: {scale: n, num_frames: 2, width_multiple: 0.125, temporal: {drop_path: 0.0}}
data: {img_size: 64, cache_dir: null}
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _train(synth_yaml, tmp_path, name: str, processes: int, batch: int) -> dict:
    config = tmp_path / "cfg.yaml"
    config.write_text(CONFIG)
    out = tmp_path / name
    launcher = [sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={processes}",
                f"--master_port={_free_port()}", "-m", "transvisdrone"] if processes > 1 else \
        [sys.executable, "-m", "transvisdrone"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run([*launcher, "train", "--data", str(synth_yaml), "--config", str(config), "--epochs", "1",
                             "--batch", str(batch), "--device", "cpu", "--out", str(out)],
                            capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    return load_checkpoint(out / "last.ckpt")


def test_two_processes_match_one_at_equal_global_batch(synth_yaml, tmp_path):
    single = _train(synth_yaml, tmp_path, "one", processes=1, batch=4)
    double = _train(synth_yaml, tmp_path, "two", processes=2, batch=2)
    assert single["train_config"]["batch"] == 4 and double["train_config"]["batch"] == 2
    # Summing gradients over processes changes float rounding, and Adam turns rounding noise in
    # near-zero gradients (rarely used relative-position biases) into updates of up to ~1e-5 on some
    # CPUs, while training on other batches (one process at batch 2) moves them by ~3e-3.
    for key, value in single["model"].items():
        torch.testing.assert_close(double["model"][key], value, rtol=1e-4, atol=1e-4, msg=key)
    steps = [state["step"].item() for state in double["optimizer"]["state"].values()]
    assert steps and min(steps) == 12  # 48 clips / global batch 4, one optimizer step each
