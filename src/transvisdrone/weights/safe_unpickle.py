"""The one unpickler that ever sees bytes from a user's file: allow-listed globals only, bounded.

PyTorch checkpoints are pickles. Loading them normally imports and runs whatever the file names,
so a malicious file can run anything. This module never hands user bytes to the `pickle` module's
own loader; `restricted_loads` first scans the opcodes (`scan_opcodes`), then unpickles with
`RestrictedUnpickler`, then bounds what came out (`check_expanded_size`):

- tensor-rebuilding functions and storage types resolve to this package's own bounded versions
  (`torch_checkpoint`); plain containers and torch value types to constructors that accept only
  the plain values pickle itself builds (`bounded_globals`), so no allowed call can iterate a
  tensor or stringify a shared structure;
- with `stubs=True` (official YOLOv5 checkpoints, which pickle whole `nn.Module` trees), classes of
  an allow-listed set of packages become inert `StubObject`s that only record their pickled
  state: nothing is imported, and calling a stub runs no code;
- every other global (`os.system`, `builtins.eval`, `torch.load`, ...) is refused.

Memory: the opcode scan bounds memo indices by the number of memo writes before them (the C
unpickler sizes its memo by the largest index), and every argument length by the bytes that
remain, so unpickling holds at most a fixed multiple of the pickle's size in Python objects
(callers cap that size). The expanded-size check then refuses object graphs whose sharing would
make a walk over them, as a tree, longer than a fixed multiple of the pickle.
"""

from __future__ import annotations

import collections
import io
import pickle
import pickletools
from collections.abc import Callable
from typing import Any

from ..errors import InputLimitError, WeightsError
from ..object_bounds import check_expanded_size, plain_children

#: Modules whose classes are replaced by stubs in YOLOv5 checkpoints: network layers, YOLOv5's own
#: classes and the NumPy / pathlib / argparse values in its training options.
STUB_MODULE_PREFIXES = ("torch.nn.modules.", "models.", "yolov5.", "utils.", "numpy", "pathlib", "argparse")

#: Opcodes that resolve objects from copyreg's extension registry, bypassing `find_class`.
REFUSED_OPCODES = {"EXT1", "EXT2", "EXT4"}
#: Opcodes that store the top of the stack in the memo under an explicit index.
MEMO_PUT_OPCODES = {"PUT", "BINPUT", "LONG_BINPUT"}
#: A walk of the unpickled objects as a tree may visit at most this many times the pickle's bytes
#: (plus `EXPANDED_ALLOWANCE`): plain sharing, such as one `betas` tuple in two optimizer groups,
#: stays far below it; a structure that doubles at each of 30 levels does not.
EXPANSION_FACTOR = 4
EXPANDED_ALLOWANCE = 100_000
#: Most dimensions of a `torch.Size` or a tensor view.
MAX_DIMS = 64


class StubObject:
    """Stands for an object of a class we do not import; keeps the pickled state as `state`."""

    origin = "?"
    args: tuple = ()  # class defaults: NEWOBJ builds stubs without calling __init__
    state: Any = None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state

    def __repr__(self) -> str:
        return f"<stub {self.origin}>"


def _plain_sequence(items: Any, what: str) -> list | tuple:
    if not isinstance(items, list | tuple):
        raise WeightsError(f"{what} built from a {type(items).__name__}, not a plain list or tuple")
    return items


def _make_set(items: Any = ()) -> set:
    return set(_plain_sequence(items, "a set"))


def _make_frozenset(items: Any = ()) -> frozenset:
    return frozenset(_plain_sequence(items, "a frozenset"))


def _make_ordered_dict(items: Any = ()) -> collections.OrderedDict:
    pairs = _plain_sequence(items, "an OrderedDict")
    if not all(isinstance(pair, list | tuple) and len(pair) == 2 for pair in pairs):
        raise WeightsError("an OrderedDict built from items that are not (key, value) pairs")
    return collections.OrderedDict(pairs)


def _make_slice(*args: Any) -> slice:
    if len(args) > 3 or not all(a is None or type(a) is int for a in args):
        raise WeightsError("a slice of values that are not integers")
    return slice(*args)


def _make_size(dims: Any = ()) -> tuple[int, ...]:
    """`torch.Size`: a short tuple of non-negative ints."""
    dims = _plain_sequence(dims, "a torch.Size")
    if len(dims) > MAX_DIMS or not all(type(d) is int and d >= 0 for d in dims):
        raise WeightsError(f"a torch.Size that is not at most {MAX_DIMS} non-negative integers")
    return tuple(dims)


def _make_device(kind: Any, index: Any = None) -> str:
    """`torch.device` as its name ("cpu", "cuda:0"): tensors are always rebuilt on the CPU."""
    if not isinstance(kind, str) or len(kind) > 32 or not (index is None or type(index) is int):
        raise WeightsError("a torch.device that is not a short name and an optional index")
    return kind if index is None else f"{kind}:{index}"


def bounded_globals() -> dict[tuple[str, str], Any]:
    """(module, name) -> constructor, for the plain containers and torch value types a file may name."""
    return {
        ("collections", "OrderedDict"): _make_ordered_dict,
        ("builtins", "set"): _make_set,
        ("__builtin__", "set"): _make_set,
        ("builtins", "frozenset"): _make_frozenset,
        ("builtins", "slice"): _make_slice,
        ("torch", "Size"): _make_size,
        ("torch", "device"): _make_device,
    }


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
        self.allowed = {**bounded_globals(), **allowed}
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
        raise WeightsError(f"refusing global {module[:80]}.{name[:80]}: loading this file would run code; only "
                           f"tensors, plain values and model structure are accepted")

    def persistent_load(self, pid: Any) -> Any:
        if self.resolve_persistent is None:
            raise WeightsError("unexpected persistent id in a plain pickle")
        return self.resolve_persistent(pid)


def scan_opcodes(data: bytes) -> None:
    """Refuse extension opcodes, memo indices beyond the memo writes so far, and truncated arguments.

    `pickletools.genops` reads each argument with a length check against the bytes that remain, so a
    length field cannot make anything allocate more than the pickle holds.

    Raises:
        WeightsError: A refused opcode or memo index; ValueError for a malformed stream.
    """
    memo_writes = 0
    for opcode, arg, position in pickletools.genops(data):
        name = opcode.name
        if name in REFUSED_OPCODES:
            raise WeightsError(f"refusing pickle opcode {name} at byte {position}")
        if name in MEMO_PUT_OPCODES:
            if not isinstance(arg, int) or not 0 <= arg <= memo_writes:
                raise WeightsError(f"pickle memo index {str(arg)[:24]} at byte {position} is beyond the "
                                   f"{memo_writes} memo entries written before it")
            memo_writes += 1
        elif name == "MEMOIZE":
            memo_writes += 1


def _children(obj: Any) -> tuple | list:
    """What `obj` holds, for the expanded-size walk: plain containers' items and a stub's state."""
    if isinstance(obj, StubObject):
        return (obj.args, obj.state)
    return plain_children(obj)


def restricted_loads(data: bytes, allowed: dict[tuple[str, str], Any],
                     persistent_load: Callable[[Any], Any] | None = None, stubs: bool = False) -> Any:
    """Unpickle `data` with `RestrictedUnpickler` between `scan_opcodes` and `check_expanded_size`.

    Raises:
        WeightsError: A refused global or opcode, or a malformed, truncated or unbounded pickle.
    """
    try:
        scan_opcodes(data)
        obj = RestrictedUnpickler(io.BytesIO(data), allowed, persistent_load, stubs).load()
        check_expanded_size(obj, EXPANSION_FACTOR * len(data) + EXPANDED_ALLOWANCE, _children)
        return obj
    except WeightsError:
        raise
    except InputLimitError as err:
        raise WeightsError(str(err)) from None
    except Exception as err:  # noqa: BLE001 - the unpickler's boundary: a hostile stream fails in many ways
        raise WeightsError(f"malformed pickle ({type(err).__name__}: {str(err)[:200]})") from None
