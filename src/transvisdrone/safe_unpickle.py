"""A restricted unpickler for PyTorch checkpoints that holds modules of code we do not have.

Official YOLOv5 checkpoints pickle whole `DetectionModel` objects. Loading them normally imports
and runs YOLOv5 code, and lets a malicious file run anything. Here only tensor-rebuilding globals
are real; module classes from an allow-listed set of packages become inert `StubObject`s that just
record their pickled state; every other global (e.g. `os.system`) is refused.
"""

from __future__ import annotations

import collections
import pickle
from typing import Any

from .errors import WeightsError

#: Globals rebuilt for real: tensors, parameters, and plain containers.
SAFE_GLOBALS: dict[tuple[str, str], Any] = {
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("builtins", "set"): set,
    ("__builtin__", "set"): set,
    ("builtins", "frozenset"): frozenset,
    ("builtins", "slice"): slice,
}

#: Globals taken from torch, resolved lazily (importing torch here would slow the CLI).
TORCH_GLOBALS = {
    ("torch._utils", "_rebuild_tensor_v2"),
    ("torch._utils", "_rebuild_parameter"),
    ("torch._utils", "_rebuild_parameter_with_state"),
    ("torch", "Size"),
    ("torch", "device"),
    ("torch", "float16"),
    ("torch", "float32"),
}

#: Modules whose classes are replaced by stubs: network layers and YOLOv5 / NumPy objects.
STUB_MODULE_PREFIXES = ("torch.nn.modules.", "models.", "yolov5.", "utils.", "numpy", "pathlib", "argparse")


class StubObject:
    """Stands for an object of a class we do not import; keeps the pickled state as `state`."""

    origin = "?"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state

    def __repr__(self) -> str:
        return f"<stub {self.origin}>"


class RestrictedUnpickler(pickle.Unpickler):
    """`pickle.Unpickler` that resolves only allow-listed globals (see module docstring)."""

    stub_classes: dict[str, type] = {}

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in SAFE_GLOBALS:
            return SAFE_GLOBALS[(module, name)]
        if (module, name) in TORCH_GLOBALS:
            import importlib

            return getattr(importlib.import_module(module), name)
        if module.startswith(STUB_MODULE_PREFIXES):  # calling a stub runs no code
            key = f"{module}.{name}"
            if key not in self.stub_classes:
                self.stub_classes[key] = type(name, (StubObject,), {"origin": key})
            return self.stub_classes[key]
        raise WeightsError(f"refusing to load global {module}.{name}: this file would run code while "
                           f"loading; only tensors and model structure are accepted")


class RestrictedPickleModule:
    """Stands in for the `pickle` module in `torch.load(pickle_module=...)`."""

    Unpickler = RestrictedUnpickler
    load = pickle.load
    __name__ = "transvisdrone.safe_unpickle"
