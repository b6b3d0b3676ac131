"""End-to-end training: outputs of a run, resume equals an uninterrupted run, clear stops."""

import csv
import math

import pytest
import torch

from transvisdrone.cli import main
from transvisdrone.engine.checkpoint import load_checkpoint
from transvisdrone.engine.distributed import DistInfo
from transvisdrone.engine.optim import ModelEMA
from transvisdrone.engine.train_config import load_train_config
from transvisdrone.engine.trainer import Trainer, TrainingError
from transvisdrone.errors import ConfigError
from transvisdrone.weights.format import model_from_weights

TINY = {"model": {"scale": "n", "num_frames": 2, "width_multiple": 0.125}, "workers": 0, "batch": 4,
        "warmup_min_iters": 2, "lr0": 0.003,
        "data": {"img_size": 64, "cache_dir": None, "augment": {"mosaic": 0.5}}}
CPU = DistInfo(0, 1, torch.device("cpu"))


def train(synth_yaml, out, epochs=1, resume=False, stop_after=None, **extra):
    cfg = load_train_config(None, {**TINY, "epochs": epochs, **extra})
    return Trainer(cfg, synth_yaml, out, CPU, resume=resume).run(stop_after)


def test_cli_run_writes_every_output(synth_yaml, tmp_path, capsys):
    config = tmp_path / "cfg.yaml"
    config.write_text("workers: 0\nwarmup_min_iters: 2\nmodel: {width_multiple: 0.125}\n"
                      "data: {cache_dir: null}\n")
    out = tmp_path / "run"
    assert main(["train", "--data", str(synth_yaml), "--model", "n", "--frames", "2", "--img", "64", "--epochs",
                 "2", "--batch", "4", "--config", str(config), "--out", str(out)]) == 0
    for name in ("config.yaml", "results.csv", "last.ckpt", "best.safetensors", "results.png"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [r["epoch"] for r in rows] == ["0", "1"] and rows[0]["val/ap50"] != ""
    assert model_from_weights(out / "best.safetensors").cfg.num_frames == 2
    assert "val AP50" in capsys.readouterr().out


def test_cli_run_trains_the_anchor_free_head_from_a_recipe(synth_yaml, tmp_path, capsys):
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text("workers: 0\nwarmup_min_iters: 2\nlr0: 0.003\nmodel: {width_multiple: 0.125, head: anchor_free}\n"
                      "data: {cache_dir: null}\nloss: {anchor_free: {topk: 8}}\n")
    out = tmp_path / "run"
    assert main(["train", "--data", str(synth_yaml), "--model", "n", "--frames", "2", "--img", "64", "--epochs",
                 "1", "--batch", "4", "--config", str(recipe), "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "anchors:" not in printed.out  # no anchors to refit
    row = next(csv.DictReader((out / "results.csv").open()))
    assert row["train/obj"] == "" and all(math.isfinite(float(row[k])) for k in ("train/box", "train/cls", "train/dfl"))
    assert float(row["train/cls"]) > 0 and row["val/ap50"] != ""
    model = model_from_weights(out / "best.safetensors")
    assert model.cfg.head == "anchor_free" and model.cfg.num_frames == 2
    assert load_train_config(out / "config.yaml", {}).loss.anchor_free.topk == 8
    assert (out / "results.png").is_file()


def test_resumed_run_equals_an_uninterrupted_one(synth_yaml, tmp_path):
    train(synth_yaml, tmp_path / "straight", epochs=2)
    train(synth_yaml, tmp_path / "split", epochs=2, stop_after=1)
    first = list(csv.DictReader((tmp_path / "split" / "results.csv").open()))
    assert len(first) == 1
    train(synth_yaml, tmp_path / "split", epochs=2, resume=True)
    a = load_checkpoint(tmp_path / "straight" / "last.ckpt")
    b = load_checkpoint(tmp_path / "split" / "last.ckpt")
    assert a["epoch"] == b["epoch"] == 1
    for key in a["model"]:
        torch.testing.assert_close(a["model"][key], b["model"][key], rtol=1e-5, atol=1e-6, msg=key)
    for key in a["ema"]["module"]:
        torch.testing.assert_close(a["ema"]["module"][key], b["ema"]["module"][key], rtol=1e-5, atol=1e-6)
    assert len(list(csv.DictReader((tmp_path / "split" / "results.csv").open()))) == 2


def test_a_run_of_non_finite_losses_stops_with_a_clear_message(synth_yaml, tmp_path):
    with pytest.warns(UserWarning, match="non-finite loss"), pytest.raises(TrainingError, match="non-finite"):
        train(synth_yaml, tmp_path / "nan", epochs=1, loss={"box": float("nan")}, max_bad_steps=3)


def test_config_and_data_errors_stop_before_the_first_step(synth_yaml, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("epochs: 1\nlearning_rate: 0.1\n")
    assert main(["train", "--data", str(synth_yaml), "--config", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert "unknown TrainConfig key(s): learning_rate" in capsys.readouterr().err
    bad.write_text("epochs: 1\ndata: {num_frames: 3}\n")  # the clip length is the model's alone
    assert main(["train", "--data", str(synth_yaml), "--config", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert "data.num_frames is not a setting: the clip length is model.num_frames" in capsys.readouterr().err
    assert main(["train", "--data", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "r")]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path / "nothing")]) == 2
    assert "last.ckpt: checkpoint not found" in capsys.readouterr().err
    assert not (tmp_path / "r" / "last.ckpt").exists()


class _InterruptedTrainer(Trainer):
    """Requests a stop, as the Ctrl-C handler does, after a number of optimizer steps."""

    steps_before_interrupt = 0

    def optimizer_step(self) -> None:
        super().optimizer_step()
        self.steps_before_interrupt -= 1
        self.stop_requested = self.steps_before_interrupt == 0


def test_ctrl_c_inside_an_epoch_saves_and_resume_continues_exactly(synth_yaml, tmp_path, capsys):
    extra = {"nominal_batch": 4, "epochs": 2}  # one optimizer step per batch
    train(synth_yaml, tmp_path / "straight", **extra)
    cfg = load_train_config(None, {**TINY, **extra})
    stopped = _InterruptedTrainer(cfg, synth_yaml, tmp_path / "split", CPU)
    stopped.steps_before_interrupt = 17  # 12 steps per epoch: stops in the middle of epoch 2
    with pytest.raises(KeyboardInterrupt):
        stopped.run()
    assert "interrupted: saved" in capsys.readouterr().out
    assert load_checkpoint(tmp_path / "split" / "last.ckpt")["partial"]["batches"] == 5
    train(synth_yaml, tmp_path / "split", resume=True, **extra)
    a = load_checkpoint(tmp_path / "straight" / "last.ckpt")["model"]
    b = load_checkpoint(tmp_path / "split" / "last.ckpt")["model"]
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-6, msg=key)


def test_time_limit_replans_the_epochs_to_the_budget(synth_yaml, tmp_path, capsys):
    out = tmp_path / "timed"
    train(synth_yaml, out, epochs=50, time_limit_h=1e-9)  # no second epoch fits
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 1 and rows[0]["val/ap50"] != ""  # the one epoch was the last: validated and saved
    state = load_checkpoint(out / "last.ckpt")
    assert state["train_config"]["epochs"] == 1 and state["train_seconds"] > 0
    assert "1 epochs fit (was 50)" in capsys.readouterr().out
    roomy = load_train_config(None, {**TINY, "epochs": 2, "time_limit_h": 10.0})
    trainer = Trainer(roomy, synth_yaml, tmp_path / "roomy", CPU)
    trainer._fit_time_limit(0, 60.0)  # one epoch a minute: 600 fit in ten hours
    assert trainer.cfg.epochs == 600


def test_ema_tau_sets_how_fast_the_weight_average_ramps_up(synth_yaml, tmp_path):
    model = torch.nn.Linear(1, 1, bias=False)
    torch.nn.init.zeros_(model.weight)
    ema = ModelEMA(model, decay=0.9999, tau=100.0)
    with torch.no_grad():
        model.weight.fill_(1.0)
    for _ in range(375):
        ema.update(model)
    kept = torch.tensor([0.9999 * (1 - math.exp(-n / 100.0)) for n in range(1, 376)]).prod()
    torch.testing.assert_close(ema.module.weight[0, 0], 1 - kept)  # the start's weight decayed away
    last_decay = 0.9999 * (1 - math.exp(-375 / 100.0))
    assert last_decay > 0.97 > 0.9999 * (1 - math.exp(-375 / 2000.0))  # YOLOv5's tau barely averages
    cfg = load_train_config(None, {**TINY, "ema_tau": 100.0})
    assert Trainer(cfg, synth_yaml, tmp_path / "run", CPU).ema.tau == 100.0
    with pytest.raises(ConfigError, match="ema_tau"):
        load_train_config(None, {**TINY, "ema_tau": 0})


def test_a_run_on_native_windows_says_so_in_its_weights(synth_yaml, tmp_path):
    from transvisdrone.weights.format import inference_setup
    from transvisdrone.weights.setup import InferenceSetup

    best = train(synth_yaml, tmp_path / "native", data={**TINY["data"], "native_windows": True})
    # the synthetic videos are colour 128x96: seen at their own scale in windows, halved at 64 px
    assert inference_setup(best) == InferenceSetup(64, native_resolution=True, scales={"colour": 1.0})
    assert inference_setup(best).input_size() is None
    plain = train(synth_yaml, tmp_path / "plain")
    assert inference_setup(plain) == InferenceSetup(64, scales={"colour": 2.0})
    assert inference_setup(plain).input_size() == 64
