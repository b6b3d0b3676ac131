"""How a weights file is meant to be run: the typed, versioned `inference` part of its metadata.

Stored as JSON under the metadata key `inference` (version 2)::

    {"version": 2, "img_size": 320, "native_resolution": false, "scales": {"grey": 1.0, "colour": 2.0},
     "verifier": "transvisdrone-n-t5-svanstrom-verifier.safetensors"}

Version 1 had no `scales`; files written before it existed carry `img_size` and `native_windows` as
loose strings. Both are read into the same type, without scales. The class names travel in the model
config.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from ..errors import WeightsError
from ..json_file import parse_json

SETUP_KEY = "inference"
SETUP_VERSION = 2
#: Kinds of camera a scale is recorded for: grey frames (thermal) and colour frames (visible).
FRAME_KINDS = ("grey", "colour")


@dataclass(frozen=True)
class InferenceSetup:
    """The settings a weights file must be run with.

    Attributes:
        img_size: Longer side of the network input the weights were trained at, in pixels.
        native_resolution: Trained on native-scale windows (`DataConfig.native_windows`): each frame
            runs at its own size (padded to the stride, never resized) unless a size is asked for.
        verifier: File name of the verifier that belongs with the weights, in their folder, or None.
        scales: Per kind of frame (`FRAME_KINDS`) the weights were trained on, the pixel scale they saw it
            at: source pixels per input pixel (the shipped weights: grey 1, their thermal 320x256 frames
            whole; colour 2, their visible 640x512 frames halved). None: not recorded.
    """

    img_size: int = 640
    native_resolution: bool = False
    verifier: str | None = None
    scales: dict[str, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.img_size, int) or isinstance(self.img_size, bool) or not 32 <= self.img_size <= 8192:
            raise WeightsError(f"inference img_size must be an integer in 32..8192, got {self.img_size!r:.40}")
        if not isinstance(self.native_resolution, bool):
            raise WeightsError(f"inference native_resolution must be true or false, got "
                               f"{self.native_resolution!r:.40}")
        name = self.verifier
        if name is not None and (not isinstance(name, str) or Path(name).name != name or name.startswith(".")):
            raise WeightsError(f"inference verifier must be a file name beside the weights, got {name!r:.80}")
        scales = self.scales
        if scales is not None and not (isinstance(scales, dict) and scales and set(scales) <= set(FRAME_KINDS)
                                       and all(_is_scale(v) for v in scales.values())):
            raise WeightsError(f"inference scales must map some of {', '.join(FRAME_KINDS)} to positive numbers, "
                               f"got {scales!r:.80}")

    def scale_for(self, kind: str) -> float | None:
        """The pixel scale to see frames of `kind` at: its recorded scale, for a kind the weights were not
        trained on the smallest recorded one; None without recorded scales."""
        if not self.scales:
            return None
        return float(self.scales.get(kind, min(self.scales.values())))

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
        version = values.pop("version", None) if isinstance(values, dict) else None
        if version not in (1, SETUP_VERSION):
            raise WeightsError(f"inference metadata must be an object of version 1 or {SETUP_VERSION}")
        known = {"img_size", "native_resolution", "verifier"} | ({"scales"} if version == SETUP_VERSION else set())
        unknown = sorted(set(values) - known)
        if unknown:
            raise WeightsError(f"unknown inference metadata key(s): {', '.join(unknown)}")
        return cls(**values)


def _is_scale(value: object) -> bool:
    """A positive, finite number of source pixels per input pixel, within 1/64..64."""
    return isinstance(value, int | float) and not isinstance(value, bool) and 1 / 64 <= value <= 64
