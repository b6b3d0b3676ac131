"""How a weights file is meant to be run: the typed, versioned `inference` part of its metadata.

Stored as JSON under the metadata key `inference` (version 1)::

    {"version": 1, "img_size": 320, "native_resolution": false,
     "verifier": "transvisdrone-n-t5-svanstrom-verifier.safetensors"}

Files written before it existed carry `img_size` and `native_windows` as loose strings; they are
read into the same type. The class names travel in the model config.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from ..errors import WeightsError
from ..json_file import parse_json

SETUP_KEY = "inference"
SETUP_VERSION = 1


@dataclass(frozen=True)
class InferenceSetup:
    """The settings a weights file must be run with.

    Attributes:
        img_size: Longer side of the network input the weights were trained at, in pixels.
        native_resolution: Trained on native-scale windows (`DataConfig.native_windows`): each frame
            runs at its own size (padded to the stride, never resized) unless a size is asked for.
        verifier: File name of the verifier that belongs with the weights, in their folder, or None.
    """

    img_size: int = 640
    native_resolution: bool = False
    verifier: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.img_size, int) or isinstance(self.img_size, bool) or not 32 <= self.img_size <= 8192:
            raise WeightsError(f"inference img_size must be an integer in 32..8192, got {self.img_size!r:.40}")
        if not isinstance(self.native_resolution, bool):
            raise WeightsError(f"inference native_resolution must be true or false, got "
                               f"{self.native_resolution!r:.40}")
        name = self.verifier
        if name is not None and (not isinstance(name, str) or Path(name).name != name or name.startswith(".")):
            raise WeightsError(f"inference verifier must be a file name beside the weights, got {name!r:.80}")

    def input_size(self, requested: int | None = None) -> int | None:
        """The network input to run at: `requested` (e.g. `--img`) if given, else None (each frame at its
        own size) for native-resolution weights, else the trained `img_size`."""
        if requested is not None:
            return requested
        return None if self.native_resolution else self.img_size

    def to_metadata(self) -> dict[str, str]:
        """The metadata entry that stores this setup."""
        return {SETUP_KEY: json.dumps({"version": SETUP_VERSION, **asdict(self)}, sort_keys=True)}

    @classmethod
    def from_metadata(cls, meta: dict[str, str]) -> InferenceSetup:
        """Read the setup of a weights file's metadata (or its legacy `img_size` / `native_windows`).

        Raises:
            WeightsError: A malformed entry, an unknown version or unknown keys.
            InputLimitError: An entry that is not JSON, or beyond `json_file.parse_json`'s bounds.
        """
        if SETUP_KEY not in meta:
            size = meta.get("img_size", "640")
            if not size.isdigit():
                raise WeightsError(f"img_size metadata must be an integer, got {size!r:.40}")
            return cls(int(size), meta.get("native_windows") == "true")
        values = parse_json(meta[SETUP_KEY])
        if not isinstance(values, dict) or values.pop("version", None) != SETUP_VERSION:
            raise WeightsError(f"inference metadata must be an object of version {SETUP_VERSION}")
        unknown = sorted(set(values) - {"img_size", "native_resolution", "verifier"})
        if unknown:
            raise WeightsError(f"unknown inference metadata key(s): {', '.join(unknown)}")
        return cls(**values)
