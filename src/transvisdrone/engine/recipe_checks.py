"""Whether a recipe stage's output file is whole: read back by the reader of its kind.

A weights file must give its inference setup and model config, a verifier file must load, JSON must
parse, a hard-negative CSV must read, an `.npz` must list its arrays, a YAML must be a mapping;
any other file must be non-empty. Cheap enough to run on every output before a stage is skipped.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from ..config import load_yaml
from ..data.hard_negatives import read_hard_negatives
from ..errors import TransVisDroneError, one_line
from ..json_file import read_json
from ..weights.format import FORMAT_NAME, inference_setup, model_config
from ..weights.safetensors_file import read_header
from ..weights.verifier_file import load_verifier


def _check_safetensors(path: Path) -> None:
    if read_header(path, "weights file")[0].get("format") == FORMAT_NAME:
        inference_setup(path)
        model_config(path)
    else:
        load_verifier(path)


def _check_npz(path: Path) -> None:
    try:
        with zipfile.ZipFile(path) as archive:
            if not archive.namelist():
                raise TransVisDroneError(f"{path}: an empty .npz")
    except zipfile.BadZipFile as err:
        raise TransVisDroneError(f"{path}: not a whole .npz ({err})") from None


def check_output(path: Path) -> str | None:
    """None if `path` exists and reads back as its kind, else why not (one line)."""
    if not path.is_file():
        return f"{path}: missing"
    readers = {".safetensors": _check_safetensors, ".json": lambda p: read_json(p, "stage output"),
               ".csv": read_hard_negatives, ".npz": _check_npz, ".yaml": load_yaml}
    try:
        if path.suffix in readers:
            readers[path.suffix](path)
        elif path.stat().st_size == 0:
            return f"{path}: empty"
    except (TransVisDroneError, OSError, ValueError) as err:
        return one_line(str(err))
    return None


def failed_outputs(paths: list[Path]) -> list[str]:
    """Why each of `paths` that fails `check_output` fails; empty when all pass."""
    return [why for why in map(check_output, paths) if why is not None]
