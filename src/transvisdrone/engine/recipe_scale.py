"""`recipe run --time-scale F`: each stage's command line shortened by F (0 < F <= 1).

The options that set a command's length, where the stage's line gives them:

- `train`: the wall-clock budget `--time HOURS` becomes F x HOURS; `--epochs N` (or, with neither on
  the line, the `epochs` of its `--config` YAML) becomes max(1, round(F x N)).
- `val`, `verifier harvest`: `--every K` becomes max(1, round(K / F)): F as many scored frames.
- `verifier train`: `--epochs N` becomes max(1, round(F x N)).

Other commands (`data hard-negatives`, `average-weights`, `verifier power`, `synth`) take the time
they take.
"""

from __future__ import annotations

from ..config import load_yaml
from ..errors import ConfigError
from .recipe import option_value
from .train_config import TrainConfig


def check_time_scale(scale: float) -> float:
    """`scale` itself, or a ConfigError unless 0 < scale <= 1."""
    if not 0 < scale <= 1:
        raise ConfigError(f"--time-scale must be in (0, 1], got {scale:g}")
    return scale


def _replace(command: list[str], option: str, value: str) -> None:
    command[command.index(option) + 1] = value


def _epochs(count: str | int, scale: float) -> str:
    return str(max(1, round(int(count) * scale)))


def _train(command: list[str], scale: float) -> None:
    hours, epochs, config = (option_value(tuple(command), o) for o in ("--time", "--epochs", "--config"))
    if hours is not None:
        _replace(command, "--time", f"{float(hours) * scale:.6g}")
    elif epochs is not None:
        _replace(command, "--epochs", _epochs(epochs, scale))
    else:
        planned = load_yaml(config).get("epochs", TrainConfig.epochs) if config else TrainConfig.epochs
        if not isinstance(planned, int):
            raise ConfigError(f"{config}: epochs must be an integer, got {planned!r:.40}")
        command += ["--epochs", _epochs(planned, scale)]


def scaled_command(command: tuple[str, ...], scale: float) -> tuple[str, ...]:
    """`command` (placeholders filled) with its length options scaled by `scale` (see the module docstring).

    Raises:
        ConfigError: A length option whose value is not a number.
    """
    if scale == 1:
        return command
    out = list(command)
    action = command[1] if command[0] == "verifier" and len(command) > 1 else None
    try:
        if command[0] == "train":
            _train(out, scale)
        elif (command[0] == "val" or action == "harvest") and "--every" in command[:-1]:
            _replace(out, "--every", str(max(1, round(int(option_value(command, "--every")) / scale))))
        elif action == "train" and "--epochs" in command[:-1]:
            _replace(out, "--epochs", _epochs(option_value(command, "--epochs"), scale))
    except ValueError as err:
        raise ConfigError(f"{' '.join(command)[:200]}: cannot scale a length option: {err}") from None
    return tuple(out)
