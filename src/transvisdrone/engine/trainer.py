"""The training loop: one `Trainer` per process, rank 0 alone logging and checkpointing.

A run folder holds `config.yaml`, `results.csv`, `last.ckpt` (every epoch, atomic), `best.safetensors`
(EMA weights with the best validation AP50) and `results.png`. `Trainer(..., resume=True)` continues
from `last.ckpt` with model, EMA, optimizer, scaler, epoch and RNG states.
"""

from __future__ import annotations

import math
import signal
import threading
import time
import warnings
from pathlib import Path

import torch
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from ..config import ModelConfig
from ..errors import TransVisDroneError
from ..inference.scale_choice import trained_scales
from ..models import build_model
from ..weights.format import save_weights
from ..weights.setup import InferenceSetup
from . import run_log
from .checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from .distributed import DistInfo, mean_over_processes
from .optim import ModelEMA, adam_optimizer, learning_rate
from .setup import build_datasets, build_loss, freeze_norm_layers, initial_model, initial_state, train_loader
from .train_config import TrainConfig
from .validate import validate


class TrainingError(TransVisDroneError):
    """Training cannot go on (e.g. the loss kept being non-finite)."""


class Trainer:
    """Train a TransVisDrone model on a data YAML into a run folder."""

    def __init__(self, cfg: TrainConfig | None, data_yaml: str | Path | None, out_dir: str | Path, dist: DistInfo,
                 resume: bool = False, epochs: int | None = None) -> None:
        """`cfg` and `data_yaml` are those of a new run; with `resume` both come from `last.ckpt`
        (`epochs` may extend a resumed run)."""
        self.out, self.dist = Path(out_dir), dist
        state = load_checkpoint(self.out / "last.ckpt") if resume else None
        if state is not None:
            cfg = TrainConfig(**{**state["train_config"], "epochs": epochs or state["train_config"]["epochs"]})
            data_yaml = data_yaml or state["data_yaml"]
        self.data_yaml = str(data_yaml)
        self.cfg, self.device, self.log = cfg, dist.device, dist.is_main
        initial = initial_state(cfg.weights, cfg.model.num_frames) if state is None and cfg.weights else None
        self.train_set, self.val_set = build_datasets(cfg, data_yaml)
        self.scales = trained_scales(self.train_set.videos, cfg.data.img_size, cfg.data.native_windows)
        if state is None:
            self.model = initial_model(cfg, self.train_set, self.log, initial).to(self.device)
        else:
            self.model = build_model(ModelConfig.from_json(state["model_config"])).to(self.device)
        self.world = dist.world_size
        self.accumulate = max(round(cfg.nominal_batch / (cfg.batch * self.world)), 1)
        decay = cfg.weight_decay * cfg.batch * self.world * self.accumulate / cfg.nominal_batch
        if cfg.freeze_norm:
            freeze_norm_layers(self.model)
        self.optimizer = adam_optimizer(self.model, decay, cfg.lr0, cfg.betas)
        self.amp = cfg.amp and self.device.type == "cuda"
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp)
        self.ema = ModelEMA(self.model, cfg.ema_decay, cfg.ema_tau) if cfg.ema_decay > 0 else None
        self.loss = build_loss(self.model, cfg, mean_over_processes if dist.distributed else None).to(self.device)
        self.start_epoch, self.first_batch, self.best_ap = 0, 0, -1.0
        self.train_seconds = 0.0  # wall time of the finished epochs, for `time_limit_h`
        self.resume_point: dict | None = None
        self.stop_requested = False
        self.pending_rng: dict | None = None
        if state is not None:
            self._restore(state)
        self.net = self.model
        if dist.distributed:
            self.net = self._wrap_ddp()
        self.loader = train_loader(self.train_set, cfg, dist.rank, self.world)
        self.validating = self.val_set is not None and self.log
        self.steps_per_epoch = len(self.loader)
        self.warmup = max(round(cfg.warmup_epochs * self.steps_per_epoch), cfg.warmup_min_iters)

    def _wrap_ddp(self) -> DistributedDataParallel:
        """The model in DistributedDataParallel (BatchNorm made SyncBatchNorm with `sync_bn` on CUDA)."""
        sync = self.cfg.sync_bn and self.device.type == "cuda"
        net = torch.nn.SyncBatchNorm.convert_sync_batchnorm(self.model) if sync else self.model
        if self.log:
            print(f"DistributedDataParallel: {self.world} process(es), backend {torch.distributed.get_backend()}"
                  + (", SyncBatchNorm" if sync else ""))
        return DistributedDataParallel(net, device_ids=[self.device.index] if self.device.index is not None else None)

    def _restore(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scaler.load_state_dict(state["scaler"])
        if self.ema is not None:
            self.ema.load_state_dict(state["ema"])
        self.start_epoch, self.best_ap = state["epoch"] + 1, state["best_ap"]
        self.train_seconds = state.get("train_seconds", 0.0)
        set_rng_state(state["rng"])
        partial = state.get("partial")
        if partial:  # stopped inside an epoch: continue after its last optimizer step
            self.start_epoch, self.first_batch = partial["epoch"], partial["batches"]
            self.pending_rng = partial["rng"]  # applied once the epoch's batch iterator exists
        run_log.truncate_after(self.out / "results.csv", self.start_epoch)

    def run(self, stop_after: int | None = None) -> Path:
        """Train the remaining epochs (or pause after epoch `stop_after`, 1-based, to be resumed);
        returns the path of the best weights."""
        if self.log:
            self.out.mkdir(parents=True, exist_ok=True)
            self.cfg.save(self.out / "config.yaml")
        writer = self._tensorboard()
        previous_handler = self._catch_ctrl_c()
        try:
            epoch = self.start_epoch
            while epoch < min(self.cfg.epochs, stop_after or self.cfg.epochs):
                started = time.time()
                row = self.train_epoch(epoch, self.first_batch)
                self.first_batch = 0
                self.train_seconds += time.time() - started
                self._fit_time_limit(epoch, self.train_seconds)
                started = time.time()
                if self.log:
                    self.end_epoch(epoch, row, writer)
                self.train_seconds += time.time() - started  # validation counts against the budget too
                epoch += 1
        except KeyboardInterrupt:
            if self.log and self.resume_point is not None:
                point = self.resume_point
                save_checkpoint(self.out / "last.ckpt", {**self.state(point["epoch"] - 1), "partial": point})
                print(f"\ninterrupted: saved {self.out / 'last.ckpt'} at epoch {point['epoch'] + 1}, batch "
                      f"{point['batches']}; continue with: transvisdrone train --resume {self.out}")
            raise
        finally:
            if previous_handler is not None:
                signal.signal(signal.SIGINT, previous_handler)
        if self.log and (stop_after is None or stop_after >= self.cfg.epochs):
            run_log.plot_results(self.out / "results.csv", self.out / "results.png")
        return self.out / "best.safetensors"

    def _fit_time_limit(self, epoch: int, elapsed: float) -> None:
        """With `time_limit_h`, set `cfg.epochs` to the epochs that fit the budget at the pace of the
        `epoch + 1` epochs done in `elapsed` seconds (at least `epoch + 1`: this one ends the run)."""
        if self.cfg.time_limit_h is None:
            return
        if self.dist.distributed:  # every process must plan the same count
            shared = torch.tensor([elapsed], device=self.device)
            torch.distributed.all_reduce(shared, op=torch.distributed.ReduceOp.MAX)
            elapsed = float(shared.item())
        fits = int(self.cfg.time_limit_h * 3600 / (elapsed / (epoch + 1)))
        planned = max(epoch + 1, fits)
        if planned != self.cfg.epochs and self.log:
            print(f"time limit {self.cfg.time_limit_h:g} h: {planned} epochs fit (was {self.cfg.epochs})")
        self.cfg.epochs = planned

    def _catch_ctrl_c(self):
        """First Ctrl-C: stop after the current batch, keeping the state of the last optimizer step;
        a second one quits at once. Returns the previous handler (None off the main thread)."""
        if threading.current_thread() is not threading.main_thread():
            return None

        def request_stop(signum: int, frame: object) -> None:
            if self.stop_requested:
                raise KeyboardInterrupt
            self.stop_requested = True
            if self.log:
                print("\nstopping after this batch (Ctrl-C again to quit at once)", flush=True)

        return signal.signal(signal.SIGINT, request_stop)

    def _should_stop(self) -> bool:
        """Whether any process was asked to stop (all processes stop at the same batch)."""
        if not self.dist.distributed:
            return self.stop_requested
        flag = torch.tensor([float(self.stop_requested)], device=self.device)
        torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
        return bool(flag.item())

    def _tensorboard(self):
        if not (self.cfg.tensorboard and self.log):
            return None
        from torch.utils.tensorboard import SummaryWriter

        return SummaryWriter(str(self.out / "tensorboard"))

    def train_epoch(self, epoch: int, first_batch: int = 0) -> dict:
        """One pass over the train loader (from batch `first_batch` when resuming inside the epoch);
        returns the epoch's mean losses, lr, skipped steps, time and time spent waiting for data."""
        self.net.train()
        if self.cfg.freeze_norm:
            freeze_norm_layers(self.model)
        self.loader.sampler.set_epoch(epoch)
        self.loader.sampler.skip(first_batch * self.cfg.batch)
        self.train_set.set_epoch(epoch)
        batches = iter(self.loader)  # draws the loader's base seed from the global RNG
        if self.pending_rng is not None:
            set_rng_state(self.pending_rng)
            self.pending_rng = None
        self.resume_point = {"epoch": epoch, "batches": first_batch, "rng": rng_state()}
        steps, start, wait = self.steps_per_epoch, time.time(), 0.0
        sums, bad, skipped, done = torch.zeros(3), 0, 0, 0
        bar = tqdm(batches, total=steps, initial=first_batch, desc=f"epoch {epoch + 1}/{self.cfg.epochs}",
                   disable=not self.log, dynamic_ncols=True)
        self.optimizer.zero_grad(set_to_none=True)
        lr = learning_rate(epoch * steps + first_batch, steps, self.cfg.epochs, self.cfg.lr0, self.cfg.lrf, self.warmup)
        ready = time.time()
        for i, batch in enumerate(bar, start=first_batch):
            wait += time.time() - ready
            lr = learning_rate(epoch * steps + i, steps, self.cfg.epochs, self.cfg.lr0, self.cfg.lrf, self.warmup)
            for group in self.optimizer.param_groups:
                group["lr"] = lr
            loss, parts = self.step_loss(batch)
            if not torch.isfinite(loss):
                bad, skipped = self._skip_step(epoch, i, bad), skipped + 1
                ready = time.time()
                continue
            bad, done = 0, done + 1
            self.scaler.scale(loss * self.world).backward()  # DDP averages gradients over ranks
            if (i + 1) % self.accumulate == 0 or i + 1 == steps:
                self.optimizer_step()
                self.resume_point = {"epoch": epoch, "batches": i + 1, "rng": rng_state()}
            sums += parts.cpu()
            rate = (i + 1 - first_batch) * self.cfg.batch * self.model.num_frames / max(time.time() - start, 1e-9)
            losses = " ".join(f"{name} {value / done:.4f}" for name, value in zip(self.loss.part_names, sums,
                                                                                  strict=True))
            bar.set_postfix_str(f"{losses} lr {lr:.2e} {rate:.1f} img/s")
            if self._should_stop():  # the model holds the state of `resume_point`: safe to save
                raise KeyboardInterrupt
            ready = time.time()
        means = (sums / done).tolist() if done else [None] * 3
        seconds = time.time() - start
        parts = {f"train/{name}": mean for name, mean in zip(self.loss.part_names, means, strict=True)}
        return {"epoch": epoch, **parts, "lr": lr, "skipped_steps": skipped, "seconds": round(seconds, 2),
                "data_wait": round(wait / max(seconds, 1e-9), 3)}

    def _skip_step(self, epoch: int, batch: int, bad: int) -> int:
        """Drop a non-finite step's gradients; stop after `max_bad_steps` in a row. Returns the new count."""
        self.optimizer.zero_grad(set_to_none=True)
        warnings.warn(f"epoch {epoch + 1} step {batch + 1}: non-finite loss, step skipped", stacklevel=3)
        if bad + 1 >= self.cfg.max_bad_steps:
            raise TrainingError(f"{bad + 1} non-finite losses in a row at epoch {epoch + 1}; stopped. "
                                f"{self.out / 'last.ckpt'} holds the last good epoch (try a lower lr0)")
        return bad + 1

    def step_loss(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        clips = batch["clips"].to(self.device, non_blocking=True)
        with torch.autocast(device_type=self.device.type, dtype=torch.float16, enabled=self.amp):
            raw = self.net(clips)
        return self.loss(raw, batch["targets"].to(self.device))

    def optimizer_step(self) -> None:
        self.scaler.unscale_(self.optimizer)
        if self.cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        self.optimizer.zero_grad(set_to_none=True)
        if self.ema is not None:
            self.ema.update(self.model)

    def end_epoch(self, epoch: int, row: dict, writer) -> None:
        """Validate, log the row, write `last.ckpt` and, on a new best AP50, `best.safetensors`."""
        final = self.ema.module if self.ema is not None else self.model
        last = epoch + 1 == self.cfg.epochs
        if self.validating and ((epoch + 1) % self.cfg.val_every == 0 or last):
            img_size = None if self.cfg.data.native_windows else self.cfg.data.img_size
            metrics = validate(final, self.val_set.videos, self.device, img_size, self.cfg.data.eval_every)
            row.update({"val/ap50": metrics.ap50, "val/precision": metrics.precision, "val/recall": metrics.recall,
                        "val/f1": metrics.f1})
            print(f"epoch {epoch + 1}: val AP50 {metrics.ap50:.4f}  P {metrics.precision:.3f}  "
                  f"R {metrics.recall:.3f}")
        ap = row.get("val/ap50")
        ap = -1.0 if ap is None or math.isnan(ap) else ap
        if ap > self.best_ap or not self.validating:
            self.best_ap = max(ap, self.best_ap)
            setup = InferenceSetup(self.cfg.data.img_size, self.cfg.data.native_windows, scales=self.scales)
            metadata = {"epoch": str(epoch + 1), **setup.to_metadata()}
            save_weights(final, self.out / "best.safetensors", metadata=metadata)
        save_checkpoint(self.out / "last.ckpt", self.state(epoch))
        run_log.append_row(self.out / "results.csv", row)
        if writer is not None:
            for key, value in row.items():
                if isinstance(value, int | float) and key != "epoch":
                    writer.add_scalar(key, value, epoch + 1)

    def state(self, epoch: int) -> dict:
        return {"epoch": epoch, "best_ap": self.best_ap, "model": self.model.state_dict(),
                "model_config": self.model.cfg.to_json(), "optimizer": self.optimizer.state_dict(),
                "scaler": self.scaler.state_dict(), "ema": self.ema.state_dict() if self.ema else None,
                "rng": rng_state(), "train_config": self.cfg.to_dict(), "data_yaml": self.data_yaml,
                "train_seconds": self.train_seconds}
