"""Averaging weights files (model soups): the mean of the tensors, kept metadata, clear refusals."""

import json

import pytest
import torch
from safetensors.torch import save_file

from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.errors import WeightsError
from transvisdrone.models import build_model
from transvisdrone.weights.averaging import average_weights
from transvisdrone.weights.format import inference_setup, load_weights, read_metadata, save_weights
from transvisdrone.weights.setup import InferenceSetup


def tiny(**kw) -> ModelConfig:
    return ModelConfig.preset("n", width_multiple=0.125, num_frames=3, **kw)


def saved(tmp_path, name: str, seed: int, img_size: str = "320", **kw):
    torch.manual_seed(seed)
    model = build_model(tiny(**kw))
    for module in model.modules():  # distinct BatchNorm statistics, so that they are averaged too
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-1, 1)
            module.num_batches_tracked.fill_(seed)
    path = tmp_path / name
    save_weights(model, path, metadata={**InferenceSetup(int(img_size)).to_metadata(), "epoch": str(seed)})
    return path


def test_the_average_is_the_mean_of_every_float_tensor(tmp_path):
    paths = [saved(tmp_path, f"w{i}.safetensors", seed=i + 1) for i in range(3)]
    meta = average_weights(paths, tmp_path / "soup.safetensors")
    _, soup = load_weights(tmp_path / "soup.safetensors")
    states = [load_weights(p)[1] for p in paths]
    for key, value in soup.items():
        if value.is_floating_point():
            torch.testing.assert_close(value, sum(s[key] for s in states) / 3)
        else:
            assert torch.equal(value, states[0][key])  # batch counters: the first file's
    bn_means = [k for k in soup if k.endswith("running_mean")]
    assert bn_means and not torch.equal(soup[bn_means[0]], states[0][bn_means[0]])
    assert read_metadata(tmp_path / "soup.safetensors") == meta
    assert inference_setup(tmp_path / "soup.safetensors") == InferenceSetup(320) and "epoch" not in meta
    assert meta["averaged_from"] == ", ".join(str(p) for p in paths)


def test_averaging_refuses_other_architectures_sizes_and_a_single_file(tmp_path):
    a = saved(tmp_path, "a.safetensors", seed=1)
    other_classes = saved(tmp_path, "classes.safetensors", seed=2, num_classes=4)
    other_size = saved(tmp_path, "size.safetensors", seed=3, img_size="640")
    with pytest.raises(WeightsError, match="classes.safetensors: its model config differs"):
        average_weights([a, other_classes], tmp_path / "out.safetensors")
    with pytest.raises(WeightsError, match="size.safetensors: its inference setup differs"):
        average_weights([a, other_size], tmp_path / "out.safetensors")
    with pytest.raises(WeightsError, match="at least two"):
        average_weights([a], tmp_path / "out.safetensors")
    assert not (tmp_path / "out.safetensors").exists()


def test_cli_averages_and_reports_a_missing_file(tmp_path, capsys):
    a, b = saved(tmp_path, "a.safetensors", seed=1), saved(tmp_path, "b.safetensors", seed=2)
    assert main(["average-weights", str(a), str(b), "--out", str(tmp_path / "soup.safetensors")]) == 0
    assert "averaged 2 weights files" in capsys.readouterr().out
    assert main(["average-weights", str(a), str(tmp_path / "missing.safetensors"),
                 "--out", str(tmp_path / "x.safetensors")]) == 2
    assert "missing.safetensors: weights file not found" in capsys.readouterr().err


def test_an_older_file_without_a_newer_config_option_averages_and_the_soup_keeps_a_common_verifier(tmp_path):
    old = saved(tmp_path, "old.safetensors", seed=1)
    _, tensors = load_weights(old)
    meta = read_metadata(old)
    config = json.loads(meta["model_config"])
    del config["head"]  # written before the head option existed: the default head
    save_file(tensors, old, metadata={**meta, "model_config": json.dumps(config),
                                      **InferenceSetup(320, verifier="v.safetensors").to_metadata()})
    new = saved(tmp_path, "new.safetensors", seed=2)
    soup = average_weights([old, new], tmp_path / "soup.safetensors")
    assert inference_setup(tmp_path / "soup.safetensors") == InferenceSetup(320)  # the verifiers differ
    assert "averaged_from" in soup
    save_file(load_weights(new)[1], new, metadata={**read_metadata(new),
                                                   **InferenceSetup(320, verifier="v.safetensors").to_metadata()})
    average_weights([old, new], tmp_path / "soup.safetensors")
    assert inference_setup(tmp_path / "soup.safetensors").verifier == "v.safetensors"
