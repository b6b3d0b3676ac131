"""Training on the device: the trainer's AMP steps on synthetic clips, and one torchrun run.

`check_training` runs `Trainer.train_epoch` for `plan.train_steps` steps of `plan.train` (or of
`plan.train_fallback` when the first runs out of GPU memory) on a synthetic dataset written for
the run, augmentation off, so that a few dozen steps lower the loss; one optimizer step per batch.
`check_torchrun` runs `torchrun --nproc_per_node 1 -m transvisdrone train` (nccl with SyncBatchNorm
on a GPU, gloo on the CPU) and checks that it joins the process group, trains and ends.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import torch
import yaml

import transvisdrone
from transvisdrone.data.config import AugmentConfig
from transvisdrone.data.synthetic import SynthConfig, write_synthetic
from transvisdrone.engine.distributed import DistInfo
from transvisdrone.engine.train_config import load_train_config
from transvisdrone.engine.trainer import Trainer

from .plan import ModelSize, Plan
from .runner import Check, Recorder

GIB = 1024**3


class RecordingTrainer(Trainer):
    """A `Trainer` that records each step's loss and start time, and the dtype of the head's outputs."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.losses: list[float] = []
        self.starts: list[float] = []
        self.head_dtypes: set[str] = set()
        self.model.head.register_forward_hook(self._note_dtype)

    def _note_dtype(self, module: torch.nn.Module, inputs: tuple, outputs: list[torch.Tensor]) -> None:
        self.head_dtypes.add(str(outputs[0].dtype).removeprefix("torch."))

    def step_loss(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        self.starts.append(time.perf_counter())  # the previous step ended with a device sync
        loss, parts = super().step_loss(batch)
        self.losses.append(float(loss.detach()))
        return loss, parts


def synthetic_dataset(folder: Path, size: ModelSize, clips: int) -> Path:
    """Two easy synthetic videos with at least `clips` frames in all, and a data YAML with a train split only."""
    per_video = math.ceil(clips / 2) + size.num_frames
    write_synthetic(folder, SynthConfig(videos=2, frames=per_video, size=(size.img_size, size.img_size * 4 // 5),
                                        seed=0, difficulty="easy"))
    spec = {"format": "dogfight", "root": ".", "names": ["drone"], "train": ["synth_000.mp4", "synth_001.mp4"]}
    (folder / "train.yaml").write_text(yaml.safe_dump(spec))
    return folder / "train.yaml"


def train_settings(size: ModelSize, batch: int, steps: int, workers: int, lr: float, cache: Path) -> dict[str, Any]:
    """`TrainConfig` overrides: `steps` optimizer steps of `batch` clips in one epoch, short warm-up, no
    augmentation, no anchor refit."""
    return {"epochs": 1, "batch": batch, "nominal_batch": batch, "workers": workers, "lr0": lr,
            "warmup_epochs": 0.0, "warmup_min_iters": min(3, steps), "autoanchor": False,
            "model": {"scale": size.scale, "num_frames": size.num_frames, "width_multiple": size.width_multiple},
            "data": {"img_size": size.img_size, "epoch_size": steps * batch,
                     "cache_dir": str(cache), "augment": dataclasses.asdict(AugmentConfig.off())}}


def _train(size: ModelSize, plan: Plan, device: torch.device, work: Path) -> tuple[RecordingTrainer, dict]:
    """Train `size` for `plan.train_steps` steps; returns the trainer and the epoch's row."""
    data = synthetic_dataset(work / f"data_{size.scale}", size, plan.train_steps * plan.train_batch)
    cfg = load_train_config(None, train_settings(size, plan.train_batch, plan.train_steps, plan.train_workers,
                                                 plan.train_lr, work / "cache"))
    trainer = RecordingTrainer(cfg, data, work / "run", DistInfo(0, 1, device))
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    return trainer, trainer.train_epoch(0)


def check_training(plan: Plan, device: str, work: Path, recorder: Recorder) -> None:
    """Record finite losses, a falling loss, AMP with an active GradScaler (CUDA), and the run's
    clips/s and peak memory per clip."""
    dev = torch.device(device)
    size, note = plan.train, None
    try:
        trainer, row = _train(size, plan, dev, work)
    except torch.cuda.OutOfMemoryError as err:
        note = f"{size.scale} ran out of memory ({str(err).splitlines()[0]}); trained {plan.train_fallback.scale}"
        torch.cuda.empty_cache()
        size = plan.train_fallback
        trainer, row = _train(size, plan, dev, work)
    losses = trainer.losses
    common = {"scale": size.scale, "img_size": size.img_size, "num_frames": size.num_frames,
              "batch": plan.train_batch, "fallback": note}
    finite = len(losses) == plan.train_steps and all(math.isfinite(v) for v in losses) and not row["skipped_steps"]
    recorder.add(Check("training", "train_losses_finite", "pass" if finite else "fail",
                       {**common, "losses": [round(v, 5) for v in losses], "skipped_steps": row["skipped_steps"]}))
    k = max(1, len(losses) // 5)
    first, last = sum(losses[:k]) / k, sum(losses[-k:]) / k
    recorder.add(Check("training", "train_loss_falls", "pass" if last < first else "fail",
                       {"first_steps_mean": round(first, 5), "last_steps_mean": round(last, 5), "steps_each": k}))
    recorder.add(_amp_check(trainer))
    recorder.add(Check("training", "train_speed_memory", "pass", {**common, **_rates(trainer, plan, dev),
                                                                   "data_wait": row["data_wait"]}))


def _amp_check(trainer: RecordingTrainer) -> Check:
    if not trainer.amp:
        return Check("training", "train_amp_grad_scaler", "skipped", reason="AMP runs on CUDA only (Trainer.amp)")
    scale = trainer.scaler.get_scale()
    ok = trainer.scaler.is_enabled() and math.isfinite(scale) and scale > 0 and trainer.head_dtypes == {"float16"}
    return Check("training", "train_amp_grad_scaler", "pass" if ok else "fail",
                 {"grad_scale": scale, "head_output_dtypes": sorted(trainer.head_dtypes)})


def _rates(trainer: RecordingTrainer, plan: Plan, device: torch.device) -> dict[str, float | None]:
    """Clips/s over the steps after the first three (warm-up), and peak device memory per clip."""
    starts = trainer.starts
    first = min(3, len(starts) - 2)
    rate = plan.train_batch * (len(starts) - 1 - first) / (starts[-1] - starts[first]) if first >= 0 else None
    out: dict[str, float | None] = {"clips_per_s": None if rate is None else round(rate, 3),
                                    "peak_gib": None, "resident_gib": None, "per_clip_gib": None}
    if device.type == "cuda":
        peak, resident = torch.cuda.max_memory_allocated(device) / GIB, torch.cuda.memory_allocated(device) / GIB
        out.update(peak_gib=round(peak, 3), resident_gib=round(resident, 3),
                   per_clip_gib=round((peak - resident) / plan.train_batch, 3))
    return out


def check_torchrun(plan: Plan, device: str, work: Path, recorder: Recorder, timeout_s: float) -> None:
    """One `torchrun --nproc_per_node 1` training run of `plan.ddp`: it must print its backend, end with
    exit status 0 within `timeout_s` and leave `last.ckpt`."""
    cuda = device.startswith("cuda")
    data = synthetic_dataset(work / "ddp_data", plan.ddp, plan.ddp_steps * 2)
    config = work / "ddp.yaml"
    settings = train_settings(plan.ddp, 2, plan.ddp_steps, 0, plan.train_lr, work / "ddp_cache")
    config.write_text(yaml.safe_dump({**settings, "sync_bn": cuda}))
    out = work / "ddp_run"
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "1", "--master_port",
               str(_free_port()), "-m", "transvisdrone", "train", "--data", str(data), "--config", str(config),
               "--epochs", "1", "--batch", "2", "--device", "cuda" if cuda else "cpu", "--out", str(out)]
    start = time.perf_counter()
    code, output = _run(command, timeout_s)
    expected = "backend nccl, SyncBatchNorm" if cuda else "backend gloo"
    ok = code == 0 and expected in output and (out / "last.ckpt").is_file()
    line = next((x for x in output.splitlines() if x.startswith("DistributedDataParallel")), None)
    recorder.add(Check("distributed", "torchrun_one_process", "pass" if ok else "fail",
                       {"exit_status": code, "expected": expected, "reported": line,
                        "seconds": round(time.perf_counter() - start, 2)},
                       reason=None if ok else output[-1500:]))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(command: list[str], timeout_s: float) -> tuple[int | None, str]:
    """Run `command` in its own process group with the package importable; (exit status or None on
    timeout, stdout and stderr). The whole group is killed if it times out or this process is interrupted."""
    root = str(Path(transvisdrone.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=timeout_s)
        return proc.returncode, output
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        output, _ = proc.communicate()
        return None, f"did not end within {timeout_s:.0f} s\n{output}"
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
