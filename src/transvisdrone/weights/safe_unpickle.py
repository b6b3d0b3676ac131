"""The one unpickler that ever sees bytes from a user's file: allow-listed globals only.

PyTorch checkpoints are pickles. Loading them normally imports and runs whatever the file names,
so a malicious file can run anything. This module never hands user bytes to the `pickle` module's
own loader; `restricted_loads` first scans the opcodes (refusing the copyreg extension opcodes,
which look objects up without `find_class`), then unpickles with `RestrictedUnpickler`:

- tensor-rebuilding functions and storage types resolve to this package's own bounded versions
  (`torch_checkpoint`), a few plain containers and torch value types to the real thing;
- with `stubs=True` (official YOLOv5 checkpoints, which pickle whole `nn.Module` trees), classes of
  an allow-listed set of packages become inert `StubObject`s that only record their pickled
  state: nothing is imported, and calling a stub runs no code;
- every other global (`os.system`, `builtins.eval`, `torch.load`, ...) is refused.
"""

from __future__ import annotations

import collections
import io
import pickle
import pickletools
from collections.abc import Callable
from typing import Any

from ..errors import WeightsError

#: Globals rebuilt for real: plain containers whose constructors run no user code.
SAFE_GLOBALS: dict[tuple[str, str], Any] = {
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("builtins", "set"): set,
    ("__builtin__", "set"): set,
    ("builtins", "frozenset"): frozenset,
    ("builtins", "slice"): slice,
}

#: Modules whose classes are replaced by stubs in YOLOv5 checkpoints: network layers, YOLOv5's own
#: classes and the NumPy / pathlib / argparse values in its training options.
STUB_MODULE_PREFIXES = ("torch.nn.modules.", "models.", "yolov5.", "utils.", "numpy", "pathlib", "argparse")

#: Opcodes that resolve objects from copyreg's extension registry, bypassing `find_class`.
REFUSED_OPCODES = {"EXT1", "EXT2", "EXT4"}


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
    """`pickle.Unpickler` that resolves only allow-listed globals (see the module docstring).

    Args:
        file: The pickle's bytes as a binary file.
        allowed: Extra (module, name) -> object the file may name (e.g. the tensor rebuilders).
        persistent_load: Resolves persistent ids (a checkpoint's tensor storages), or None to refuse them.
        stubs: Stand stubs in for classes of `STUB_MODULE_PREFIXES` instead of refusing them.
    """

    def __init__(self, file: io.BufferedIOBase, allowed: dict[tuple[str, str], Any],
                 persistent_load: Callable[[Any], Any] | None, stubs: bool) -> None:
        super().__init__(file)
        self.allowed = {**SAFE_GLOBALS, **allowed}
        self.resolve_persistent = persistent_load
        self.stubs = stubs
        self.stub_classes: dict[str, type] = {}

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in self.allowed:
            return self.allowed[(module, name)]
        if self.stubs and module.startswith(STUB_MODULE_PREFIXES):
            key = f"{module}.{name}"
            if key not in self.stub_classes:
                self.stub_classes[key] = type("Stub", (StubObject,), {"origin": key})
            return self.stub_classes[key]
        raise WeightsError(f"refusing global {module}.{name}: loading this file would run code; only "
                           f"tensors, plain values and model structure are accepted")

    def persistent_load(self, pid: Any) -> Any:
        if self.resolve_persistent is None:
            raise WeightsError("unexpected persistent id in a plain pickle")
        return self.resolve_persistent(pid)


def restricted_loads(data: bytes, allowed: dict[tuple[str, str], Any],
                     persistent_load: Callable[[Any], Any] | None = None, stubs: bool = False) -> Any:
    """Unpickle `data` with `RestrictedUnpickler` after scanning its opcodes.

    Raises:
        WeightsError: A refused global or opcode, or a malformed or truncated pickle.
    """
    try:
        for opcode, _, position in pickletools.genops(data):
            if opcode.name in REFUSED_OPCODES:
                raise WeightsError(f"refusing pickle opcode {opcode.name} at byte {position}")
        return RestrictedUnpickler(io.BytesIO(data), allowed, persistent_load, stubs).load()
    except WeightsError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, KeyError, IndexError,
            RecursionError, MemoryError, OverflowError, UnicodeDecodeError) as err:
        raise WeightsError(f"malformed pickle ({type(err).__name__}: {err})") from None
