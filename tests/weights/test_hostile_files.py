"""Every entry point that reads a file a user may have received refuses the hostile corpus
(`hostile_files`): exit 2 with one line naming the file, no code run, nothing written."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from hostile_files import json_corpus, pickle_corpus, safetensors_corpus, valid_verifier
from transvisdrone.api import Detector
from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.engine.checkpoint import load_checkpoint
from transvisdrone.errors import TransVisDroneError
from transvisdrone.models import build_model
from transvisdrone.weights.format import save_weights
from transvisdrone.weights.verifier_file import load_verifier
from transvisdrone.weights.yolov5 import convert_yolov5

#: One case of each kind of pickle, given to the entry points that expect safetensors or JSON.
PICKLE_SAMPLE = ("bare-p0-os.system", "bare-p5-builtins.eval", "zip-p2-importlib.import_module",
                 "torch-legacy-subprocess.Popen", "torch-zip-torch.load", "zip-path-traversal", "zip-truncated",
                 "empty")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    root = tmp_path_factory.mktemp("hostile")
    sentinel = root / "PWNED"
    pickles = pickle_corpus(root / "pt", sentinel)
    sample = {name: pickles[name] for name in PICKLE_SAMPLE}
    return {"root": root, "sentinel": sentinel, "pickles": pickles, "sample": sample,
            "safetensors": safetensors_corpus(root / "safetensors"), "json": json_corpus(root / "json", sentinel)}


def _files(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*")}


def _check_refusals(argv_of: Callable[[Path, Path], list[str]], cases: dict[str, Path], corpus: dict,
                    workdir: Path, capsys: pytest.CaptureFixture) -> None:
    """Run `main(argv_of(file, out))` on every case: exit 2, one error line naming the file, nothing created."""
    failures = []
    for name, path in cases.items():
        out = workdir / f"out-{name}"
        before = _files(workdir)
        code = main(argv_of(path, out))
        err = capsys.readouterr().err.strip().splitlines()
        created = _files(workdir) - before
        if code != 2 or len(err) != 1 or path.name not in err[0] or ": error: " not in err[0] or created \
                or corpus["sentinel"].exists():
            failures.append(f"{name}: exit {code}, stderr {err[-3:]}, created {sorted(map(str, created))[:3]}, "
                            f"code ran: {corpus['sentinel'].exists()}")
    assert not failures, "\n".join(failures)


def test_convert_yolov5_refuses_every_hostile_pickle(corpus, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _check_refusals(lambda f, out: ["convert-yolov5", str(f), str(out / "o.safetensors")],
                    {**corpus["pickles"], **corpus["safetensors"]}, corpus, tmp_path, capsys)


def test_train_refuses_hostile_initial_weights_and_resume_checkpoints(corpus, synth_yaml, tmp_path, capsys,
                                                                     monkeypatch):
    monkeypatch.chdir(tmp_path)
    _check_refusals(lambda f, out: ["train", "--data", str(synth_yaml), "--weights", str(f), "--out", str(out),
                                    "--epochs", "1", "--device", "cpu"],
                    {**corpus["pickles"], **corpus["safetensors"]}, corpus, tmp_path, capsys)
    runs = tmp_path.parent / f"{tmp_path.name}-runs"
    cases = {}
    for name, path in corpus["pickles"].items():
        (runs / name).mkdir(parents=True)
        shutil.copy(path, runs / name / "last.ckpt")
        cases[name] = runs / name / "last.ckpt"
    _check_refusals(lambda f, out: ["train", "--resume", str(f.parent)], cases, corpus, tmp_path, capsys)
    assert sorted(p.name for p in runs.rglob("*") if p.is_file()) == ["last.ckpt"] * len(cases)


WEIGHTS_COMMANDS: dict[str, Callable[[Path, Path, dict], list[str]]] = {
    "info": lambda f, out, ctx: ["info", "--weights", str(f)],
    "detect": lambda f, out, ctx: ["detect", str(ctx["video"]), "--weights", str(f), "--out", str(out)],
    "val": lambda f, out, ctx: ["val", "--weights", str(f), "--data", str(ctx["data"]), "--out", str(out),
                                "--cache-dir", str(out / "cache")],
    "export": lambda f, out, ctx: ["export", "--weights", str(f), "--out", str(out / "model.onnx")],
    "demo": lambda f, out, ctx: ["demo", "--weights", str(f), "--out", str(out)],
    "average-weights": lambda f, out, ctx: ["average-weights", str(ctx["weights"]), str(f), "--out",
                                            str(out / "soup.safetensors")],
    "verifier harvest": lambda f, out, ctx: ["verifier", "harvest", "--weights", str(f), "--data",
                                             str(ctx["data"]), "--out", str(out / "crops.npz")],
    "detect --verifier": lambda f, out, ctx: ["detect", str(ctx["video"]), "--weights", str(ctx["weights"]),
                                              "--verifier", str(f), "--out", str(out)],
    "val --verifier": lambda f, out, ctx: ["val", "--weights", str(ctx["weights"]), "--verifier", str(f),
                                           "--data", str(ctx["data"]), "--out", str(out),
                                           "--cache-dir", str(out / "cache")],
    "demo --verifier": lambda f, out, ctx: ["demo", "--verifier", str(f), "--out", str(out)],
}


@pytest.fixture(scope="module")
def weights_context(synth_yaml, tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("valid")
    save_weights(build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125)), folder / "valid.safetensors")
    return {"data": synth_yaml, "video": synth_yaml.parent / "synth_000.mp4", "weights": folder / "valid.safetensors",
            "verifier": valid_verifier(folder / "verifier.safetensors")}


@pytest.mark.parametrize("command", sorted(WEIGHTS_COMMANDS))
def test_weights_and_verifier_options_refuse_hostile_files(command, corpus, weights_context, tmp_path, capsys,
                                                           monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv_of = WEIGHTS_COMMANDS[command]
    _check_refusals(lambda f, out: argv_of(f, out, weights_context), {**corpus["safetensors"], **corpus["sample"]},
                    corpus, tmp_path, capsys)


JSON_COMMANDS: dict[str, Callable[[Path, Path, dict], list[str]]] = {
    "val --predictions": lambda f, out, ctx: ["val", "--predictions", str(f), "--out", str(out)],
    "data hard-negatives": lambda f, out, ctx: ["data", "hard-negatives", str(f), "--out", str(out / "hard.csv")],
    "aot-eval --gt": lambda f, out, ctx: ["aot-eval", "--gt", str(f), "--results", str(f)],
    "verifier train": lambda f, out, ctx: ["verifier", "train", str(f), "--out", str(out / "v.safetensors")],
}


@pytest.mark.parametrize("command", sorted(JSON_COMMANDS))
def test_json_and_crop_inputs_refuse_hostile_files(command, corpus, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv_of = JSON_COMMANDS[command]
    _check_refusals(lambda f, out: argv_of(f, out, {}), {**corpus["json"], **corpus["sample"]}, corpus, tmp_path,
                    capsys)


def test_aot_eval_refuses_hostile_results_beside_valid_ground_truth(corpus, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    gt = tmp_path.parent / f"{tmp_path.name}-gt.json"
    entity = {"time": 0, "flight_id": "f1", "img_name": "f1_0000.png", "id": "Airplane1", "bb": [100, 100, 30, 30],
              "blob": {"frame": 0, "range_distance_m": 500}, "labels": {"is_above_horizon": -1}}
    gt.write_text(json.dumps({"metadata": {}, "samples": {"f1": {"metadata": {"fps": 10}, "entities": [entity]}}}))
    _check_refusals(lambda f, out: ["aot-eval", "--gt", str(gt), "--results", str(f)],
                    {**corpus["json"], **corpus["sample"]}, corpus, tmp_path, capsys)


LIBRARY_LOADERS: dict[str, Callable[[Path], object]] = {
    "Detector.from_weights": lambda f: Detector.from_weights(f),
    "Detector.from_weights(verifier=)": lambda f: Detector.from_weights(verifier=f),
    "load_verifier": load_verifier,
    "convert_yolov5": convert_yolov5,
    "load_checkpoint": load_checkpoint,
}


@pytest.mark.parametrize("loader", sorted(LIBRARY_LOADERS))
def test_python_api_loaders_raise_a_named_error(loader, corpus):
    failures = []
    for name, path in {**corpus["pickles"], **corpus["safetensors"]}.items():
        try:
            LIBRARY_LOADERS[loader](path)
            failures.append(f"{name}: loaded")
        except TransVisDroneError as err:
            if path.name not in str(err):
                failures.append(f"{name}: error does not name the file: {err}")
        if corpus["sentinel"].exists():
            failures.append(f"{name}: code ran")
    assert not failures, "\n".join(failures)


MEMORY_PROBE = """
import json, resource, sys
from transvisdrone.errors import TransVisDroneError
from transvisdrone.engine.checkpoint import load_checkpoint
from transvisdrone.metrics.predictions_file import read_predictions_file
from transvisdrone.weights.verifier_file import load_verifier
from transvisdrone.weights.format import model_from_weights
from transvisdrone.weights.yolov5 import convert_yolov5
loaders = {"convert": convert_yolov5, "checkpoint": load_checkpoint, "weights": model_from_weights,
           "verifier": load_verifier, "json": read_predictions_file}
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
for kind, path in json.loads(sys.argv[1]):
    try:
        loaders[kind](path)
        sys.exit(f"{path} loaded")
    except TransVisDroneError:
        pass
print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) // 1024)
"""


@pytest.mark.skipif(sys.platform != "linux", reason="ru_maxrss in kilobytes is Linux's")
def test_refusing_the_whole_corpus_allocates_under_256_mb(corpus):
    """In a fresh process: the peak memory over every refusal stays within 256 MB of the start."""
    pickles = [str(p) for p in corpus["pickles"].values()]
    safetensors = [str(p) for p in corpus["safetensors"].values()]
    cases = [[kind, p] for p in pickles for kind in ("convert", "checkpoint")]
    cases += [[kind, p] for p in safetensors for kind in ("weights", "verifier")]
    cases += [["json", str(p)] for p in corpus["json"].values()]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, "-c", MEMORY_PROBE, json.dumps(cases)], capture_output=True, text=True,
                            env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    grown_mb = int(result.stdout.strip().splitlines()[-1])
    assert grown_mb < 256, f"peak memory grew by {grown_mb} MB while refusing the corpus"
    assert not corpus["sentinel"].exists()
