"""tools/ship_weights.py: the shipped file holds the run's tensors unchanged plus their provenance."""

import importlib.util
import json
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from transvisdrone.config import ModelConfig
from transvisdrone.models import build_model
from transvisdrone.models.verifier import ClipVerifier, VerifierConfig
from transvisdrone.weights.format import inference_setup, read_metadata, save_weights
from transvisdrone.weights.safetensors_file import read_header
from transvisdrone.weights.setup import InferenceSetup
from transvisdrone.weights.verifier_file import load_verifier, save_verifier

SCRIPT = Path(__file__).resolve().parents[2] / "tools" / "ship_weights.py"


def load_script():
    spec = importlib.util.spec_from_file_location("ship_weights", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_shipping_copies_the_tensors_and_adds_trained_on_recipe_and_scores(tmp_path):
    torch.manual_seed(0)
    model = build_model(ModelConfig.preset("n", width_multiple=0.125, num_frames=3))
    run = tmp_path / "run"
    save_weights(model, run / "best.safetensors", metadata={"img_size": "320"})
    result = {"every": 60, "scored_frames": 1326, "targets": 483, "ap50": 0.61234, "ap50_coco": 0.6201,
              "precision": 0.7, "recall": 0.55, "fppi_confusers": 0.123}
    (tmp_path / "row.json").write_text(json.dumps(result))
    out = tmp_path / "shipped.safetensors"

    load_script().main([str(run), "--result", str(tmp_path / "row.json"), "--trained-on", "real drones",
                        "--recipe", "configs/x.yaml", "--out", str(out)])

    shipped, source = load_file(str(out)), load_file(str(run / "best.safetensors"))
    assert shipped.keys() == source.keys()
    for key, value in source.items():
        torch.testing.assert_close(shipped[key], value, atol=0, rtol=0)
    meta = read_metadata(out)
    assert meta["trained_on"] == "real drones" and meta["recipe"] == "configs/x.yaml"
    assert inference_setup(out) == InferenceSetup(320, False, "transvisdrone-n-t5-svanstrom-verifier.safetensors")
    assert ModelConfig.from_json(meta["model_config"]).num_frames == 3
    assert meta["scores"].startswith("Svanström validation split (every 60th frame: 1326 frames")
    assert "AP50 (11-point) 0.612" in meta["scores"] and "0.12 false alarms" in meta["scores"]


def test_the_scores_line_names_the_split_of_a_protocol_row():
    row = {"split": "test", "every": 4, "scored_frames": 7084, "targets": 2344, "ap50": 0.7, "ap50_coco": 0.71,
           "precision": 0.8, "recall": 0.7, "fppi_confusers": 0.01}
    assert load_script().scores_line(row).startswith("Svanström test split (every 4th frame: 7084 frames")


def test_a_verifier_file_is_copied_beside_the_weights_with_what_it_was_trained_on(tmp_path):
    torch.manual_seed(0)
    run = tmp_path / "run"
    save_weights(build_model(ModelConfig.preset("n", width_multiple=0.125, num_frames=3)), run / "best.safetensors",
                 metadata={"img_size": "320"})
    (tmp_path / "row.json").write_text(json.dumps({"split": "test", "every": 4, "scored_frames": 10, "targets": 5,
                                                   "ap50": 0.5, "ap50_coco": 0.5, "precision": 0.5,
                                                   "recall": 0.5, "fppi_confusers": 0.0}))
    verifier = ClipVerifier(VerifierConfig())
    save_verifier(verifier, tmp_path / "trained.safetensors", metadata={"invert": "0.5"})
    out = tmp_path / "assets" / "shipped.safetensors"
    out.parent.mkdir()
    args = [str(run), "--result", str(tmp_path / "row.json"), "--trained-on", "x", "--recipe", "y", "--out", str(out),
            "--verifier", "v.safetensors", "--verifier-file", str(tmp_path / "trained.safetensors")]
    with pytest.raises(SystemExit):
        load_script().main(args)  # without --verifier-trained-on
    load_script().main([*args, "--verifier-trained-on", "crops of train + val"])

    copied = load_verifier(out.parent / "v.safetensors")
    for key, value in verifier.state_dict().items():
        torch.testing.assert_close(copied.state_dict()[key], value, atol=0, rtol=0)
    meta = read_header(out.parent / "v.safetensors", "verifier file")[0]
    assert meta["trained_on"] == "crops of train + val" and meta["invert"] == "0.5"
