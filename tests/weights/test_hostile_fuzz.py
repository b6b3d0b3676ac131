"""A fuzzer over the entry points that read files a user may have received: hypothesis draws hostile
files from grammars (`hostile_strategies`), and each runs through the real CLI in a process of its
own under memory and CPU limits (`hostile_runner`).

Every run must end as a clean refusal: exit 2, one line on stderr naming the file, no traceback,
nothing written, no code run, and peak memory within the file's size plus `MEMORY_MARGIN_MB`.
A mutation of a valid file may leave it valid; such a run may also succeed (exit 0, the same
memory bound). The budget is `TRANSVISDRONE_FUZZ_EXAMPLES` examples per strategy (a few dozen in
the suite; `benchmarks/fuzz_hostile.py` runs thousands and writes what it tried and found).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import struct
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis", reason="the fuzzer needs the test-only `hypothesis` package")
from hypothesis import HealthCheck, given, settings  # noqa: E402

from hostile_files import valid_verifier  # noqa: E402
from hostile_regressions import regression_cases  # noqa: E402
from hostile_runner import HostileRunner, Outcome  # noqa: E402
from hostile_strategies import (  # noqa: E402
    checkpoint_entry_mutations,
    json_documents,
    npz_archives,
    object_pickles,
    pickle_programs,
    safetensors_files,
    torch_zip_bytes,
    zip_mutations,
)
from transvisdrone.config import ModelConfig  # noqa: E402
from transvisdrone.engine.checkpoint import rng_state  # noqa: E402
from transvisdrone.engine.optim import adam_optimizer  # noqa: E402
from transvisdrone.engine.train_config import TrainConfig  # noqa: E402
from transvisdrone.engine.verifier_training import CropSet, save_crops  # noqa: E402
from transvisdrone.models import build_model  # noqa: E402
from transvisdrone.weights.format import save_weights  # noqa: E402

EXAMPLES = int(os.environ.get("TRANSVISDRONE_FUZZ_EXAMPLES", "12"))
REPORT = os.environ.get("TRANSVISDRONE_FUZZ_REPORT")
#: Peak memory a run may take beyond the file's own size (the README's stated bound).
MEMORY_MARGIN_MB = 256
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=REPORT is None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])

#: The data YAML the checkpoints name, which does not exist: a mutation that leaves a checkpoint valid
#: ends with a refusal of it instead of a training run.
MISSING_DATA = "missing-data.yaml"
#: entry point -> argv for (hostile file, output folder); `train --resume` reads `<folder>/last.ckpt`.
ENTRY_POINTS: dict[str, Callable[[Path, Path], list[str]]] = {
    "convert-yolov5": lambda f, out: ["convert-yolov5", str(f), str(out / "o.safetensors")],
    "train --resume": lambda f, out: ["train", "--resume", str(f.parent)],
    "info --weights": lambda f, out: ["info", "--weights", str(f), "--img", "64"],
    "verifier power": lambda f, out: ["verifier", "power", str(f), "1.5", "--out", str(out / "v.safetensors")],
    "verifier train": lambda f, out: ["verifier", "train", str(f), "--out", str(out / "v.safetensors"),
                                      "--epochs", "1", "--frames", "2", "--no-progress"],
    "val --predictions": lambda f, out: ["val", "--predictions", str(f), "--out", str(out / "val")],
    "data hard-negatives": lambda f, out: ["data", "hard-negatives", str(f), "--out", str(out / "hard.csv")],
}
KINDS = {"checkpoint": ("convert-yolov5", "train --resume"), "safetensors": ("info --weights", "verifier power"),
         "npz": ("verifier train",), "json": ("val --predictions", "data hard-negatives")}
SUFFIXES = {"checkpoint": "last.ckpt", "safetensors": "hostile.safetensors", "npz": "hostile.npz",
            "json": "hostile.json"}


class Fuzzer:
    """Writes each drawn file, runs it through the entry points of its kind, and counts the outcomes."""

    def __init__(self, runner: HostileRunner, root: Path) -> None:
        self.runner, self.root, self.cases = runner, root, 0
        self.sentinel = root / "PWNED"
        self.outcomes: Counter[str] = Counter()
        self.findings: list[dict] = []

    def check(self, kind: str, data: bytes, may_succeed: bool = False, strategy: str = "") -> None:
        """Assert that the entry points of `kind` refuse `data` cleanly (or, with `may_succeed`, load it)."""
        self.cases += 1
        case = self.root / f"case-{self.cases}"
        case.mkdir()
        path = case / SUFFIXES[kind]
        path.write_bytes(data)
        problems = self.problems(kind, path, may_succeed)
        if problems:
            self.findings.append({"strategy": strategy, "file": str(path), "problems": problems})
        else:
            shutil.rmtree(case)
        assert not problems, "\n".join(problems)

    def problems(self, kind: str, path: Path, may_succeed: bool = False) -> list[str]:
        """What went wrong when the entry points of `kind` read `path` (in a folder of its own)."""
        case = path.parent
        problems = []
        for entry in KINDS[kind]:
            out = case / "out"
            before = set(case.rglob("*"))
            outcome = self.runner.run(ENTRY_POINTS[entry](path, out))
            found = self._problems(outcome, path, may_succeed, set(case.rglob("*")) - before)
            self.outcomes[f"{entry}: {'refused' if outcome.exit_code == 2 else f'exit {outcome.exit_code}'}"] += 1
            if found:
                problems.append(f"{entry}: {', '.join(found)}; stderr {outcome.stderr.strip()[-300:]!r}")
            shutil.rmtree(out, ignore_errors=True)
        return problems

    def _problems(self, outcome: Outcome, path: Path, may_succeed: bool, created: set[Path]) -> list[str]:
        ok_exit = outcome.exit_code == 0 and may_succeed and not outcome.timed_out
        found = [] if ok_exit else outcome.problems(path.name, MISSING_DATA)
        if outcome.peak_mb > path.stat().st_size / 2**20 + MEMORY_MARGIN_MB:
            found.append(f"peak memory {outcome.peak_mb:.0f} MB over the file's size + {MEMORY_MARGIN_MB} MB")
        if created and not ok_exit:
            found.append(f"left {sorted(p.name for p in created)[:3]}")
        if self.sentinel.exists():
            found.append("code ran")
        return found


@pytest.fixture(scope="module")
def fuzzer(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("fuzz")
    with HostileRunner(root / "runner") as runner:
        fuzz = Fuzzer(runner, root)
        yield fuzz
    if REPORT:
        report = {"cases": fuzz.cases, "runs": runner.runs, "outcomes": dict(sorted(fuzz.outcomes.items())),
                  "findings": fuzz.findings}
        Path(REPORT).write_text(json.dumps(report, indent=1))


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """Small valid files of each kind, the bases that the mutation strategies change."""
    folder = tmp_path_factory.mktemp("valid")
    cfg = ModelConfig.preset("n", num_frames=2, width_multiple=0.0625)
    model = build_model(cfg)
    save_weights(model, folder / "w.safetensors")
    weights = (folder / "w.safetensors").read_bytes()
    verifier = valid_verifier(folder / "v.safetensors").read_bytes()
    train_cfg = TrainConfig(model=cfg)
    optimizer = adam_optimizer(model, train_cfg.weight_decay, train_cfg.lr0, train_cfg.betas)
    for p in model.parameters():
        p.grad = p.detach().clone()
    optimizer.step()
    state = {"epoch": 0, "best_ap": 0.1, "model": model.state_dict(), "model_config": cfg.to_json(),
             "optimizer": optimizer.state_dict(), "scaler": {}, "ema": None, "rng": rng_state(),
             "train_config": train_cfg.to_dict(), "data_yaml": str(folder / MISSING_DATA),
             "train_seconds": 1.0}
    crops = CropSet(np.zeros((2, 2, 8, 8, 3), np.uint8), np.zeros(2, np.float32), np.array([True, False]),
                    np.zeros(2, np.float32), np.zeros(2, np.int32), np.array(["a"]))
    save_crops(folder / "c.npz", crops)
    return {"weights": weights, "verifier": verifier, "state": state, "npz": (folder / "c.npz").read_bytes()}


def _header(data: bytes) -> tuple[dict, bytes]:
    size = struct.unpack("<Q", data[:8])[0]
    return json.loads(data[8:8 + size]), data[8 + size:]


def test_every_past_break_is_refused_within_the_bound(fuzzer, valid_files, tmp_path_factory):
    cases = regression_cases(tmp_path_factory.mktemp("regressions"), valid_files["state"])
    if importlib.util.find_spec("yolov5") is not None:
        assert sum(name.startswith("yolov5-") for name in cases) == 4
    failures = []
    for name, (kind, path) in cases.items():
        case = path.parent / f"case-{name}"
        case.mkdir()
        moved = case / ("last.ckpt" if kind == "checkpoint" else path.name)
        path.rename(moved)
        failures += [f"{name}: {problem}" for problem in fuzzer.problems(kind, moved)]
    assert not failures, "\n".join(failures)


def test_the_valid_bases_load(fuzzer, valid_files, tmp_path):
    """The fuzzer's bases are valid, so what breaks a mutation is the mutation (these runs succeed)."""
    for name, args in (("w.safetensors", ["info", "--weights", "{}", "--img", "64"]),
                       ("v.safetensors", ["verifier", "power", "{}", "1.5", "--out", str(tmp_path / "o")])):
        (tmp_path / name).write_bytes(valid_files["weights" if name == "w.safetensors" else "verifier"])
        outcome = fuzzer.runner.run([a.replace("{}", str(tmp_path / name)) for a in args])
        assert outcome.exit_code == 0, outcome.stderr


@FUZZ
@given(data=hypothesis.strategies.data())
def test_opcode_grammar_pickles_are_refused(fuzzer, data):
    program = data.draw(pickle_programs(fuzzer.sentinel))
    fuzzer.check("checkpoint", torch_zip_bytes(program, {"0": b"\0" * 4}), strategy="pickle_programs")


@FUZZ
@given(data=hypothesis.strategies.data())
def test_generated_object_pickles_are_refused(fuzzer, data):
    program, storages = data.draw(object_pickles(fuzzer.sentinel))
    fuzzer.check("checkpoint", torch_zip_bytes(program, storages), strategy="object_pickles")


@FUZZ
@given(data=hypothesis.strategies.data())
def test_zip_mutations_of_a_checkpoint_are_refused(fuzzer, valid_files, data):
    base = _saved(valid_files["state"])
    fuzzer.check("checkpoint", data.draw(zip_mutations(base)), may_succeed=False, strategy="zip_mutations")


@FUZZ
@given(data=hypothesis.strategies.data())
def test_checkpoint_entry_mutations_are_refused_before_resuming(fuzzer, valid_files, data):
    fuzzer.check("checkpoint", data.draw(checkpoint_entry_mutations(valid_files["state"])),
                 strategy="checkpoint_entry_mutations")


@FUZZ
@given(data=hypothesis.strategies.data())
def test_safetensors_mutations_are_refused_or_load(fuzzer, valid_files, data):
    base = valid_files["weights"] if data.draw(hypothesis.strategies.booleans()) else valid_files["verifier"]
    fuzzer.check("safetensors", data.draw(safetensors_files(*_header(base))), may_succeed=True,
                 strategy="safetensors_files")


@FUZZ
@given(data=hypothesis.strategies.data())
def test_json_documents_are_refused_or_scored(fuzzer, data):
    fuzzer.check("json", data.draw(json_documents()), may_succeed=True, strategy="json_documents")


@FUZZ
@given(data=hypothesis.strategies.data())
def test_npz_mutations_are_refused(fuzzer, valid_files, data):
    fuzzer.check("npz", data.draw(npz_archives(valid_files["npz"])), may_succeed=True, strategy="npz_archives")


def _saved(state: dict) -> bytes:
    import io

    import torch

    buffer = io.BytesIO()
    torch.save(state, buffer)
    return buffer.getvalue()
