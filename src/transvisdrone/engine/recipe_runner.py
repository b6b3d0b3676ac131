"""Run a recipe's stages in order in this process, skipping finished ones and resuming a killed run.

`RUNS_DIR/recipe-state.json` (rewritten atomically after every change) records the time scale and,
per stage, its status (`running`, `done`, `skipped`, `failed`, `interrupted`), its command line and
its seconds. A stage is skipped while no stage before it ran in this call, its record (if any) says
it finished with the same command line, and every output passes `recipe_checks.check_output`.
Otherwise it runs, and so does every stage after it (their inputs may have changed): a `train`
stage left `running`, `failed` or `interrupted` with a `last.ckpt` continues with `train --resume`;
any other stage starts afresh in an emptied run folder.
"""

from __future__ import annotations

import json
import shlex
import shutil
import time
from collections.abc import Callable
from pathlib import Path

from ..errors import ConfigError
from ..json_file import read_json
from ..weights.format import atomic_write
from .recipe import SHIP_STAGE, Recipe, RecipeError, Stage, fill, option_value
from .recipe_checks import failed_outputs
from .recipe_scale import scaled_command
from .recipe_ship import ship

STATE_FILE = "recipe-state.json"
UNFINISHED = ("running", "failed", "interrupted")

#: Runs one `transvisdrone` command line (`cli.main`): argv without the program name -> exit code.
CommandRunner = Callable[[list[str]], int]


def planned(recipe: Recipe, runs_dir: Path, scale: float) -> list[tuple[Stage, tuple[str, ...], list[Path]]]:
    """(stage, command line with placeholders filled and lengths scaled, outputs) of each stage."""
    names = [s.name for s in recipe.stages]
    plan = []
    for i, stage in enumerate(recipe.stages):
        command = tuple(fill(a, stage, runs_dir, names[:i]) for a in stage.command)
        plan.append((stage, scaled_command(command, scale), [Path(fill(o, stage, runs_dir, names[:i]))
                                                             for o in stage.outputs]))
    return plan


def ship_paths(recipe: Recipe, runs_dir: Path) -> dict[str, Path]:
    """The `ship` section's weights, verifier and metrics files, placeholders filled."""
    stage, names = Stage(SHIP_STAGE, (), (), f"{recipe.path}: ship"), [s.name for s in recipe.stages]
    return {key: Path(fill(recipe.ship[key], stage, runs_dir, names)) for key in ("weights", "verifier", "metrics")}


def command_line(argv: tuple[str, ...] | list[str]) -> str:
    return shlex.join(["transvisdrone", *argv])


def _load_state(path: Path, recipe: Recipe, scale: float) -> dict:
    if not path.is_file():
        return {"recipe": str(recipe.path), "time_scale": scale, "stages": {}}
    state = read_json(path, "recipe state")
    if not isinstance(state, dict) or not isinstance(state.get("stages"), dict):
        raise ConfigError(f"{path}: not a recipe state file; remove it or choose another --out")
    if state.get("time_scale") != scale:
        raise ConfigError(f"{path}: the stages there ran at --time-scale {state.get('time_scale')}, not {scale:g}; "
                          "give that scale again or choose another --out")
    return state


def _save_state(path: Path, state: dict) -> None:
    text = json.dumps(state, indent=1) + "\n"
    atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def _argv(stage: Stage, command: tuple[str, ...], record: dict, fresh: bool, runs_dir: Path) -> tuple[str, ...]:
    """What to run: `train --resume RUN` for a training stage killed with a `last.ckpt`, else the stage's
    command in an emptied run folder."""
    run = option_value(command, "--out") if command[0] == "train" else None
    if not fresh and run is not None and record.get("status") in UNFINISHED and (Path(run) / "last.ckpt").is_file():
        kept = [a for o in ("--device", "--threads") if (v := option_value(command, o)) for a in (o, v)]
        return ("train", "--resume", run, *kept)
    shutil.rmtree(runs_dir / stage.name, ignore_errors=True)
    (runs_dir / stage.name).mkdir(parents=True)
    return command


def _run_stage(stage: Stage, argv: tuple[str, ...], outputs: list[Path], record: dict, state: dict,
               save: Callable[[], None], run_command: CommandRunner) -> None:
    """Run one stage, recording it in `state` before and after; a failure raises `RecipeError`."""
    resumed = argv[:2] == ("train", "--resume")
    before = record.get("seconds", 0.0) if resumed else 0.0
    state["stages"][stage.name] = record = {**record, "status": "running", "ran": command_line(argv),
                                            "resumed": resumed, "seconds": before}
    save()
    start = time.perf_counter()
    try:
        code = run_command(list(argv))
    except BaseException as err:
        record.update(status="interrupted" if isinstance(err, KeyboardInterrupt) else "failed",
                      seconds=round(before + time.perf_counter() - start, 2))
        save()
        raise
    record["seconds"] = round(before + time.perf_counter() - start, 2)
    bad = failed_outputs(outputs) if code == 0 else []
    record["status"] = "done" if code == 0 and not bad else "interrupted" if code == 130 else "failed"
    save()
    if code != 0:
        raise RecipeError(f"{stage.where}: stage {stage.name}: `{record['ran']}` exited with code {code}")
    if bad:
        raise RecipeError(f"{stage.where}: stage {stage.name}: its output fails its check: {bad[0]}")


def run_recipe(recipe: Recipe, runs_dir: Path, scale: float, run_command: CommandRunner,
               log: Callable[[str], None] = print) -> dict:
    """Run (or skip) every stage of `recipe` into `runs_dir`, then write the final weights; returns the state.

    Raises:
        ConfigError: A missing input, or a state file of another time scale.
        RecipeError: A stage that failed or whose outputs fail their check (naming stage and file).
    """
    missing = [f"{path} (made by: {how})" for path, how in recipe.inputs.items() if not Path(path).exists()]
    if missing:
        raise ConfigError(f"{recipe.path}: missing inputs: {'; '.join(missing)}")
    state_path = runs_dir / STATE_FILE
    state = _load_state(state_path, recipe, scale)
    runs_dir.mkdir(parents=True, exist_ok=True)
    began, ran = time.perf_counter(), False
    for stage, command, outputs in planned(recipe, runs_dir, scale):
        record = state["stages"].get(stage.name, {})
        line = command_line(command)
        if not ran and record.get("status", "done") in ("done", "skipped") and record.get("command", line) == line \
                and not failed_outputs(outputs):
            state["stages"][stage.name] = {**record, "status": "skipped", "command": line}
            _save_state(state_path, state)
            log(f"[{stage.name}] skipped: its outputs are there ({', '.join(map(str, outputs))})")
            continue
        argv = _argv(stage, command, record, ran, runs_dir)
        log(f"[{stage.name}] {command_line(argv)}")
        record = {**record, "command": line}
        _run_stage(stage, argv, outputs, record, state, lambda: _save_state(state_path, state), run_command)
        ran = True
        log(f"[{stage.name}] done in {state['stages'][stage.name]['seconds']:.1f} s")
    _ship(recipe, runs_dir, scale, state, ran, lambda: _save_state(state_path, state), log)
    state["seconds"] = round(time.perf_counter() - began, 2)
    _save_state(state_path, state)
    return state


def _ship(recipe: Recipe, runs_dir: Path, scale: float, state: dict, ran: bool, save: Callable[[], None],
          log: Callable[[str], None]) -> None:
    """Write the final weights and verifier under `runs_dir/ship`, unless nothing ran and they are whole."""
    out_dir, name = runs_dir / SHIP_STAGE, recipe.ship["name"]
    outputs = [out_dir / f"{name}.safetensors", out_dir / f"{name}-verifier.safetensors"]
    if not ran and state["stages"].get(SHIP_STAGE, {}).get("status") in ("done", "skipped") \
            and not failed_outputs(outputs):
        state["stages"][SHIP_STAGE]["status"] = "skipped"
        log(f"[{SHIP_STAGE}] skipped: {outputs[0]} and {outputs[1]} are there")
        return
    paths, start = ship_paths(recipe, runs_dir), time.perf_counter()
    names = ", ".join(s.name for s in recipe.stages)
    provenance = {"trained_on": recipe.ship["trained_on"], "verifier_trained_on": recipe.ship["verifier_trained_on"],
                  "recipe": f"{recipe.path} (stages {names}; `transvisdrone recipe run`, time scale {scale:g})",
                  "time_scale": f"{scale:g}"}
    written = ship(paths["weights"], paths["verifier"], paths["metrics"], out_dir, name, provenance)
    state["stages"][SHIP_STAGE] = {"status": "done", "command": f"ship {' '.join(map(str, paths.values()))}",
                                   "seconds": round(time.perf_counter() - start, 2)}
    save()
    log(f"[{SHIP_STAGE}] wrote {written[0]} and {written[1]}")
