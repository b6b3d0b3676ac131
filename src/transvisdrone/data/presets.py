"""The published split protocols, as data-YAML split entries (`preset: nps` in a data YAML).

- NPS-Drones (Dogfight, TransVisDrone): train clips 1-36, val 37-40, test 41-50.
- FL-Drones: the first half of every video's frames is train, the second half test; no val.
- AOT: flight-id lists, one id a line, in `train_flights.txt`, `val_flights.txt` and
  `test_flights.txt` under the dataset root (TransVisDrone used part 1: 516 train, 300 val and
  171 test flights).
"""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError

PRESETS = ("nps", "fl-drones", "aot")


def _nps_entry(clip: int, fmt: str) -> str:
    if fmt == "yolo":
        return f"**/Clip_{clip:03d}_*"  # per-frame images of the clip, in any folder
    return f"Clip_{clip:03d}*"  # video file or frame folder (label files are ignored)


def preset_splits(name: str, fmt: str) -> dict[str, list[Any]]:
    """Split entries of preset `name` for data format `fmt`.

    Raises:
        ConfigError: Unknown preset, or a preset that does not exist for `fmt`.
    """
    if name == "nps":
        if fmt not in ("dogfight", "yolo"):
            raise ConfigError(f"preset 'nps' needs format dogfight or yolo, got {fmt!r}")
        clips = {"train": range(1, 37), "val": range(37, 41), "test": range(41, 51)}
        return {split: [_nps_entry(c, fmt) for c in ids] for split, ids in clips.items()}
    if name == "fl-drones":
        if fmt != "dogfight":
            raise ConfigError(f"preset 'fl-drones' needs format dogfight, got {fmt!r}")
        return {
            "train": [{"path": "Video_*", "span": [0.0, 0.5]}],
            "val": [],
            "test": [{"path": "Video_*", "span": [0.5, 1.0]}],
        }
    if name == "aot":
        if fmt != "aot":
            raise ConfigError(f"preset 'aot' needs format aot, got {fmt!r}")
        return {split: [f"{split}_flights.txt"] for split in ("train", "val", "test")}
    raise ConfigError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
