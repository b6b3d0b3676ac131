"""Data YAML files: which videos form each split, in which annotation format.

    format: dogfight            # dogfight | yolo | aot | mot
    root: ../shared/data/svanstrom   # relative to this YAML file
    names: [drone]
    preset: nps                 # optional: fill train/val/test from a published protocol
    annotations: groundtruth.json    # aot only, relative to root (this is the default)
    train: [ir/IR_DRONE_0[1-9]*.mp4]
    val: [{path: extra/*.mp4, unlabelled: true}]
    test: [ir/IR_DRONE_00*.mp4, {path: Video_*.mp4, span: [0.5, 1.0]}]
    # dogfight only: another class, from other label files (NAME.objects.txt beside NAME.mp4)
    train: [{path: ir/IR_BIRD_*.mp4, label_suffix: .objects.txt, class: bird}]

A split entry is a glob pattern relative to root (videos, frame folders, per-frame images, MOT
sequence folders; for aot, flight ids or a `.txt` / `.json` list of flight ids), or a mapping
with `path`, optional `unlabelled` (the entry has no label files) and `span` (the fraction of each
video's frames that belong to the split). Dogfight files carry no class column, so their boxes are
class 0 (the first of `names`); an entry may name another `class` of `names` for its boxes and
read them from `NAME + label_suffix` instead of `NAME.txt`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import load_yaml
from ..errors import ConfigError
from .formats.dogfight import DOGFIGHT_LABEL_SUFFIX
from .presets import preset_splits

FORMATS = ("dogfight", "yolo", "aot", "mot")
SPLITS = ("train", "val", "test")
_KEYS = {"format", "root", "names", "preset", "annotations", *SPLITS}
_ENTRY_KEYS = {"path", "unlabelled", "span", "label_suffix", "class"}


@dataclass(frozen=True)
class SplitEntry:
    """One item of a split list.

    Attributes:
        pattern: Glob relative to the dataset root (for aot: flight-id pattern or id-list file).
        unlabelled: The matched videos have no labels; a missing label file is then no error.
        span: (start, stop) fraction of each matched video whose frames belong to the split.
        label_suffix: Dogfight label file of video `NAME.mp4`: `NAME + label_suffix`.
        class_name: Class of every box of the entry's dogfight files (None: the first of `names`).
    """

    pattern: str
    unlabelled: bool = False
    span: tuple[float, float] = (0.0, 1.0)
    label_suffix: str = DOGFIGHT_LABEL_SUFFIX
    class_name: str | None = None


@dataclass
class DatasetSpec:
    """A parsed data YAML.

    Attributes:
        path: The YAML file.
        format: Annotation format, one of `FORMATS`.
        root: Dataset root folder (absolute).
        names: Class names.
        splits: Split name -> entries.
        annotations: AOT groundtruth file (absolute), None for other formats.
    """

    path: Path
    format: str
    root: Path
    names: list[str]
    splits: dict[str, list[SplitEntry]] = field(default_factory=dict)
    annotations: Path | None = None


def _entry(path: Path, split: str, value: Any) -> SplitEntry:
    where = f"{path}: {split} entry {value!r}"
    if isinstance(value, str):
        return SplitEntry(value)
    if not isinstance(value, dict) or "path" not in value:
        raise ConfigError(f"{where}: expected a glob pattern or a mapping with 'path'")
    unknown = sorted(set(value) - _ENTRY_KEYS)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(_ENTRY_KEYS))}"
        )
    span = value.get("span", (0.0, 1.0))
    if (
        not isinstance(span, (list, tuple))
        or len(span) != 2
        or not all(isinstance(s, (int, float)) for s in span)
        or not 0 <= span[0] < span[1] <= 1
    ):
        raise ConfigError(f"{where}: span must be [start, stop] fractions with 0 <= start < stop <= 1")
    suffix = value.get("label_suffix", DOGFIGHT_LABEL_SUFFIX)
    if not isinstance(suffix, str) or not suffix.endswith(".txt"):
        raise ConfigError(f"{where}: label_suffix must be a file-name ending in .txt, e.g. .objects.txt")
    class_name = value.get("class")
    if class_name is not None and not isinstance(class_name, str):
        raise ConfigError(f"{where}: class must be one of the names, got {class_name!r}")
    return SplitEntry(str(value["path"]), bool(value.get("unlabelled", False)),
                      (float(span[0]), float(span[1])), suffix, class_name)


def _check_classes(path: Path, fmt: str, names: list[str], splits: dict[str, list[SplitEntry]]) -> None:
    for split, entries in splits.items():
        for entry in entries:
            where = f"{path}: {split} entry {entry.pattern!r}"
            custom = entry.class_name is not None or entry.label_suffix != DOGFIGHT_LABEL_SUFFIX
            if custom and fmt != "dogfight":
                raise ConfigError(f"{where}: label_suffix and class are only used by format dogfight")
            if entry.class_name is not None and entry.class_name not in names:
                raise ConfigError(f"{where}: class {entry.class_name!r} is not in names {names}")


def _split_list(path: Path, split: str, value: Any) -> list[SplitEntry]:
    if value is None:
        return []
    if isinstance(value, (str, dict)):
        value = [value]
    if not isinstance(value, list):
        raise ConfigError(f"{path}: {split} must be a list of patterns, got {type(value).__name__}")
    return [_entry(path, split, v) for v in value]


def load_dataset_spec(path: str | Path) -> DatasetSpec:
    """Parse and check a data YAML (files are opened later, by `load_split`).

    Raises:
        ConfigError: Missing file, unknown keys, unknown format or preset, bad entries.
    """
    path = Path(path)
    data = load_yaml(path)
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(_KEYS))}")
    fmt = data.get("format")
    if fmt not in FORMATS:
        raise ConfigError(f"{path}: format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    names = data.get("names")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{path}: names must be a non-empty list of class names, e.g. [drone]")
    root = (path.parent / str(data.get("root", "."))).resolve()
    if not root.is_dir():
        raise ConfigError(f"{path}: root {data.get('root', '.')!r} is not a folder (resolved to {root})")
    raw = preset_splits(str(data["preset"]), fmt) if "preset" in data else {}
    raw.update({s: data[s] for s in SPLITS if s in data})
    splits = {s: _split_list(path, s, raw.get(s)) for s in SPLITS}
    _check_classes(path, fmt, names, splits)
    annotations = (root / str(data.get("annotations", "groundtruth.json"))) if fmt == "aot" else None
    if "annotations" in data and fmt != "aot":
        raise ConfigError(f"{path}: 'annotations' is only used by format aot")
    return DatasetSpec(path, fmt, root, list(names), splits, annotations)
