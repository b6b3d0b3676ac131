"""`transvisdrone recipe run`: a whole recipe end to end, a rerun that skips it, a stopped run that
resumes where it stopped; the shipped recipe's command lines; clear errors."""

import json
from pathlib import Path

import pytest

from transvisdrone.cli import main
from transvisdrone.engine.recipe_scale import scaled_command
from transvisdrone.weights.format import inference_setup, read_metadata
from transvisdrone.weights.safetensors_file import read_header

REPO = Path(__file__).resolve().parents[2]
SYNTHETIC = REPO / "configs" / "recipes" / "synthetic-recipe.yaml"
SHIPPED = REPO / "configs" / "recipes" / "shipped" / "recipe.yaml"


def _state(runs: Path) -> dict:
    return json.loads((runs / "recipe-state.json").read_text())


def _outputs(runs: Path) -> dict[Path, int]:
    """Every file under `runs` but the state, with its modification time (ns)."""
    return {p: p.stat().st_mtime_ns for p in runs.rglob("*") if p.is_file() and p.name != "recipe-state.json"}


def test_the_synthetic_recipe_runs_skips_and_resumes(tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)  # the recipe names its configs from the repository root
    runs = tmp_path / "runs"
    assert main(["recipe", "run", str(SYNTHETIC), "--out", str(runs), "--time-scale", "0.5"]) == 0
    state = _state(runs)
    names = ["data", "t1", "t2", "mine", "negatives", "hardneg", "soup", "harvest", "verifier", "power", "test", "ship"]
    assert list(state["stages"]) == names and state["time_scale"] == 0.5
    assert all(state["stages"][n]["status"] == "done" and state["stages"][n]["seconds"] >= 0 for n in names)
    assert "--every 6" in state["stages"]["mine"]["command"]  # 3 / 0.5: half the scored frames
    for path in ("t1/best.safetensors", "mine/predictions.json", "negatives/hard_negatives.csv", "harvest/crops.npz",
                 "power/verifier-p15.safetensors", "test/metrics.json"):
        assert (runs / path).is_file(), path
    weights = runs / "ship" / "transvisdrone-synthetic.safetensors"
    meta = read_metadata(weights)
    assert meta["time_scale"] == "0.5" and "time scale 0.5" in meta["recipe"] and "generated" in meta["trained_on"]
    assert meta["scores"].startswith("test split of ") and "AP50 (11-point)" in meta["scores"]
    assert inference_setup(weights).verifier == "transvisdrone-synthetic-verifier.safetensors"
    assert read_header(weights.parent / inference_setup(weights).verifier, "verifier")[0]["time_scale"] == "0.5"

    before = _outputs(runs)
    assert main(["recipe", "run", str(SYNTHETIC), "--out", str(runs), "--time-scale", "0.5"]) == 0
    assert all(s["status"] == "skipped" for s in _state(runs)["stages"].values())
    assert _outputs(runs) == before  # nothing recomputed

    def killed(*args, **kwargs):
        raise RuntimeError("killed")

    (runs / "soup" / "best.safetensors").unlink()
    monkeypatch.setattr("transvisdrone.weights.averaging.average_weights", killed)
    with pytest.raises(RuntimeError, match="killed"):
        main(["recipe", "run", str(SYNTHETIC), "--out", str(runs), "--time-scale", "0.5"])
    stages = _state(runs)["stages"]
    assert stages["soup"]["status"] == "failed" and stages["hardneg"]["status"] == "skipped"
    monkeypatch.undo()
    monkeypatch.chdir(REPO)

    state = _state(runs)  # as a run killed inside the hardneg training leaves it
    state["stages"]["hardneg"]["status"] = "interrupted"
    (runs / "recipe-state.json").write_text(json.dumps(state))
    assert main(["recipe", "run", str(SYNTHETIC), "--out", str(runs), "--time-scale", "0.5"]) == 0
    stages, after = _state(runs)["stages"], _outputs(runs)
    assert [n for n in names if stages[n]["status"] == "skipped"] == names[:5]
    assert all(after[p] == t for p, t in before.items() if p.relative_to(runs).parts[0] in names[:5])
    assert stages["hardneg"]["resumed"] and stages["hardneg"]["ran"].endswith(
        f"train --resume {runs / 'hardneg'} --device cpu")
    assert all(stages[n]["status"] == "done" for n in names[5:]) and (runs / "soup" / "best.safetensors").is_file()
    assert main(["recipe", "run", str(SYNTHETIC), "--out", str(runs)]) == 2  # another time scale: refused


def test_the_shipped_recipe_prints_its_commands_scaled(capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    assert main(["recipe", "run", str(SHIPPED), "--out", "runs/shipped", "--dry-run", "--time-scale", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "transvisdrone train --data configs/svanstrom.yaml --config configs/recipes/shipped/1-t1.yaml " \
           "--time 0.12 --threads 2 --device cpu --out runs/shipped/v2-stage1-t1" in out
    assert "--hard-negatives runs/shipped/list-stage2/hard_negatives.csv" in out
    assert "--split test --every 40 --no-cache" in out and "{" not in out.replace("# ship", "")
    assert "--epochs 1" in out  # 5 epochs x 0.1, at least one


def test_time_scale_shortens_the_length_options():
    assert scaled_command(("train", "--time", "1.2", "--out", "r"), 0.5) == ("train", "--time", "0.6", "--out", "r")
    assert scaled_command(("train", "--epochs", "5"), 0.5) == ("train", "--epochs", "2")
    assert scaled_command(("val", "--every", "4"), 0.25) == ("val", "--every", "16")
    assert scaled_command(("verifier", "train", "c.npz", "--epochs", "10"), 0.01)[-1] == "1"
    soup = ("average-weights", "a", "b", "--out", "c")
    assert scaled_command(soup, 0.1) == soup


def _recipe(tmp_path: Path, stage: str) -> Path:
    path = tmp_path / "recipe.yaml"
    path.write_text("stages:\n" + stage + "ship: {weights: w, verifier: v, metrics: m, name: n, trained_on: t, "
                    "verifier_trained_on: t}\n")
    return path


@pytest.mark.parametrize(("stage", "message"), [
    ("  - {name: a, command: [fly, x], outputs: [o]}\n", "recipe.yaml:2: stage a: unknown subcommand 'fly'"),
    ("  - {name: a, command: [val, --weights, '{stage:b}/w'], outputs: [o]}\n", "{stage:b} names no earlier stage"),
    ("  - {name: a, command: [val, '{outdir}'], outputs: [o]}\n", "unknown placeholder {outdir}"),
    ("  - {name: a, command: [val]}\n", "exactly name, command and outputs"),
])
def test_a_bad_recipe_is_refused_naming_file_and_line(tmp_path, capsys, stage, message):
    assert main(["recipe", "run", str(_recipe(tmp_path, stage)), "--out", str(tmp_path / "runs")]) == 2
    assert message in capsys.readouterr().err


def test_a_stage_whose_output_fails_its_check_stops_the_recipe(tmp_path, capsys):
    recipe = _recipe(tmp_path, "  - {name: data, command: [synth, '{out}', --videos, 1, --frames, 2, --size, 64x64], "
                               "outputs: ['{out}/data.yaml', '{out}/missing.json']}\n")
    assert main(["recipe", "run", str(recipe), "--out", str(tmp_path / "runs")]) == 1
    assert f"stage data: its output fails its check: {tmp_path / 'runs' / 'data' / 'missing.json'}: missing" \
           in capsys.readouterr().err
    assert _state(tmp_path / "runs")["stages"]["data"]["status"] == "failed"


def test_train_takes_the_hard_negative_list_on_its_line():
    from transvisdrone.cli import build_parser
    from transvisdrone.commands.train import overrides

    args = build_parser().parse_args(["train", "--data", "d.yaml", "--hard-negatives", "h.csv"])
    assert overrides(args) == {"data": {"hard_negatives": "h.csv"}}
