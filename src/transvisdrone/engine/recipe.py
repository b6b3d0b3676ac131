"""A training recipe: the stages that make a set of weights, read from YAML, in order.

    inputs:                       # files the recipe needs, and how each is made
      - {path: configs/svanstrom.yaml, made_by: python tools/make_svanstrom_yaml.py}
    stages:
      - name: stage1-t1
        command: [train, --data, configs/svanstrom.yaml, --config, 1-t1.yaml, --out, "{out}"]
        outputs: ["{out}/best.safetensors"]
      - name: mine
        command: [val, --weights, "{stage:stage1-t1}/best.safetensors", ..., --out, "{out}"]
        outputs: ["{out}/predictions.json"]
    ship:                         # the final weights, written with their provenance
      weights: "{stage:...}/best.safetensors"
      verifier: "{stage:...}/verifier.safetensors"
      metrics: "{stage:test}/metrics.json"
      name: transvisdrone-n-t5-svanstrom
      trained_on: ...
      verifier_trained_on: ...

Every stage has a run folder of its own, `RUNS_DIR/NAME`: `{out}` in its command and outputs is that
folder, `{stage:NAME}` the folder of an earlier stage. `--time-scale F` shortens each stage through
the options on its line (`scaled_command`).
"""

from __future__ import annotations

import re
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..config import load_yaml
from ..errors import ConfigError, TransVisDroneError

_PLACEHOLDER = re.compile(r"\{([^{}]*)\}")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,79}")
#: The name of the last step (writing the final weights) and of its folder under the out folder.
SHIP_STAGE = "ship"
SHIP_KEYS = ("weights", "verifier", "metrics", "name", "trained_on", "verifier_trained_on")


class RecipeError(TransVisDroneError):
    """A recipe cannot go on: a stage failed, or its outputs fail their check."""


@dataclass(frozen=True)
class Stage:
    """One step of a recipe: a `transvisdrone` command line and the files that mark it done.

    Attributes:
        name: Unique name; also the name of its run folder under the recipe's out folder.
        command: Subcommand and arguments, placeholders unfilled (`["train", "--out", "{out}"]`).
        outputs: Files the command writes, placeholders unfilled.
        where: `FILE:LINE` of the stage in the recipe, for errors.
    """

    name: str
    command: tuple[str, ...]
    outputs: tuple[str, ...]
    where: str


@dataclass(frozen=True)
class Recipe:
    """A recipe file: inputs (path -> how it is made), stages in order, the `ship` section."""

    path: Path
    inputs: dict[str, str]
    stages: tuple[Stage, ...]
    ship: dict[str, str]


def _stage_lines(text: str) -> list[int]:
    """1-based line of each item of the top-level `stages` list (composed, never constructed)."""
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    if not isinstance(root, yaml.MappingNode):
        return []
    for key, value in root.value:
        if key.value == "stages" and isinstance(value, yaml.SequenceNode):
            return [item.start_mark.line + 1 for item in value.value]
    return []


def _strings(values: object, where: str, what: str) -> tuple[str, ...]:
    """`values` as a non-empty tuple of strings (YAML numbers become their text)."""
    if not isinstance(values, list) or not values or not all(isinstance(v, str | int | float) for v in values):
        raise ConfigError(f"{where}: {what} must be a non-empty list of strings")
    return tuple(str(v) for v in values)


def _stage(entry: object, where: str, earlier: list[str], commands: Collection[str]) -> Stage:
    if not isinstance(entry, dict) or set(entry) != {"name", "command", "outputs"}:
        raise ConfigError(f"{where}: a stage is a mapping of exactly name, command and outputs")
    name = entry["name"]
    if not isinstance(name, str) or not _NAME.fullmatch(name) or name in (*earlier, SHIP_STAGE):
        raise ConfigError(f"{where}: stage name {name!r:.80} must be new, not {SHIP_STAGE!r}, and of letters, "
                          "digits, '.', '_' or '-'")
    command = _strings(entry["command"], where, "command")
    if command[0] not in commands:
        raise ConfigError(f"{where}: stage {name}: unknown subcommand {command[0]!r:.80} "
                          f"(one of {', '.join(sorted(commands))})")
    stage = Stage(name, command, _strings(entry["outputs"], where, "outputs"), where)
    for text in (*stage.command, *stage.outputs):
        fill(text, stage, Path("."), earlier)  # placeholders must name earlier stages
    return stage


def load_recipe(path: str | Path, commands: Collection[str]) -> Recipe:
    """Read and check a recipe YAML; `commands` are the subcommand names a stage may run.

    Raises:
        ConfigError: A malformed recipe, naming the file and the stage's line.
    """
    path = Path(path)
    data = load_yaml(path)
    unknown = set(data) - {"inputs", "stages", "ship"}
    if unknown or not isinstance(data.get("stages"), list) or not data["stages"]:
        raise ConfigError(f"{path}: a recipe is a mapping of a non-empty `stages` list, optional `inputs` and "
                          f"`ship`" + (f" (unknown: {', '.join(sorted(map(str, unknown)))[:200]})" if unknown else ""))
    lines = _stage_lines(path.read_text())
    stages: list[Stage] = []
    for i, entry in enumerate(data["stages"]):
        where = f"{path}:{lines[i]}" if i < len(lines) else f"{path}: stage {i + 1}"
        stages.append(_stage(entry, where, [s.name for s in stages], commands))
    inputs = data.get("inputs") or []
    if not isinstance(inputs, list) or not all(isinstance(i, dict) and set(i) == {"path", "made_by"}
                                               and all(isinstance(v, str) for v in i.values()) for i in inputs):
        raise ConfigError(f"{path}: inputs must be a list of {{path, made_by}} mappings of strings")
    ship = data.get("ship")
    if not isinstance(ship, dict) or set(ship) != set(SHIP_KEYS) or not all(isinstance(v, str) for v in ship.values()):
        raise ConfigError(f"{path}: ship must be a mapping of the strings {', '.join(SHIP_KEYS)}")
    if not _NAME.fullmatch(ship["name"]):
        raise ConfigError(f"{path}: ship name {ship['name']!r:.80} must be a plain file stem")
    names = [s.name for s in stages]
    for key in ("weights", "verifier", "metrics"):
        fill(ship[key], Stage(SHIP_STAGE, (), (), f"{path}: ship"), Path("."), names)
    return Recipe(path, {i["path"]: i["made_by"] for i in inputs}, tuple(stages), ship)


def fill(text: str, stage: Stage, runs_dir: Path, earlier: Collection[str]) -> str:
    """`text` with `{out}` -> `runs_dir/stage.name` and `{stage:NAME}` -> `runs_dir/NAME` filled in.

    Raises:
        ConfigError: Another placeholder, or a `{stage:NAME}` that names no earlier stage.
    """
    def one(match: re.Match) -> str:
        key = match.group(1)
        if key == "out":
            return str(runs_dir / stage.name)
        if key.startswith("stage:") and key[6:] in earlier:
            return str(runs_dir / key[6:])
        if key.startswith("stage:"):
            raise ConfigError(f"{stage.where}: stage {stage.name}: {{{key}}} names no earlier stage")
        raise ConfigError(f"{stage.where}: stage {stage.name}: unknown placeholder {{{key}}} "
                          "(known: {out}, {stage:NAME})")

    return _PLACEHOLDER.sub(one, text)


def option_value(command: tuple[str, ...], option: str) -> str | None:
    """The value after `option` in `command`, or None."""
    return command[command.index(option) + 1] if option in command[:-1] else None
