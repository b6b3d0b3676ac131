"""Read PyTorch `.pt` / `.ckpt` files without `torch.load`, so no unrestricted unpickler sees them.

Only PyTorch's zip format (the default of `torch.save` since PyTorch 1.6, and the format of every
YOLOv5 v6.0+ release) is read: a zip archive holding `<archive>/data.pkl`, the object pickle whose
persistent ids name tensor storages, and `<archive>/data/<key>`, each storage's raw bytes. The
legacy format (a bare pickle stream) and plain pickles are refused before any unpickling: they
cannot be read without handing user bytes to a general-purpose loader.

Every storage is checked against its zip member (stored, not compressed; exactly `numel` elements
long), and every tensor view against its storage, so memory stays within the file's own size.
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

import torch

from ..errors import WeightsError
from .safe_unpickle import restricted_loads

#: Storage class names of PyTorch's persistent ids -> element dtype.
STORAGE_DTYPES = {
    "DoubleStorage": torch.float64, "FloatStorage": torch.float32, "HalfStorage": torch.float16,
    "BFloat16Storage": torch.bfloat16, "LongStorage": torch.int64, "IntStorage": torch.int32,
    "ShortStorage": torch.int16, "CharStorage": torch.int8, "ByteStorage": torch.uint8,
    "BoolStorage": torch.bool, "UntypedStorage": torch.uint8,
}
DTYPE_NAMES = ("float64", "float32", "float16", "bfloat16", "int64", "int32", "int16", "int8", "uint8", "bool")


class StorageType:
    """What `torch.<X>Storage` resolves to inside a checkpoint: just its element dtype."""

    def __init__(self, dtype: torch.dtype) -> None:
        self.dtype = dtype


def rebuild_tensor(storage: torch.Tensor, offset: int, size: tuple, stride: tuple, *_: Any) -> torch.Tensor:
    """`torch._utils._rebuild_tensor_v2`, bounded: a strided view of a flat storage tensor.

    Args:
        storage: Tensor[numel], one storage of the checkpoint.
        offset, size, stride: The view, in elements; it must lie inside the storage.
    """
    if not isinstance(storage, torch.Tensor) or storage.dim() != 1:
        raise WeightsError("a tensor refers to something that is not a storage")
    if not (isinstance(offset, int) and all(isinstance(v, int) and v >= 0 for v in (*size, *stride))
            and len(size) == len(stride) and offset >= 0):
        raise WeightsError(f"invalid tensor geometry: offset {offset!r}, size {size!r}, stride {stride!r}")
    if 0 not in size:
        last = offset + sum((n - 1) * s for n, s in zip(size, stride, strict=True))
        if last >= storage.numel():
            raise WeightsError(f"a tensor of size {tuple(size)} reaches element {last} of a storage "
                               f"of {storage.numel()}")
    return storage.as_strided(tuple(size), tuple(stride), offset)


def rebuild_parameter(data: torch.Tensor, requires_grad: Any = False, hooks: Any = None, *_: Any) -> torch.Tensor:
    """`torch._utils._rebuild_parameter(_with_state)`: the parameter's data (hooks are refused)."""
    if not isinstance(data, torch.Tensor) or hooks:
        raise WeightsError("a parameter without tensor data, or with backward hooks")
    return data


def checkpoint_globals() -> dict[tuple[str, str], Any]:
    """The globals a checkpoint pickle may name, each mapped to a bounded or inert object."""
    allowed: dict[tuple[str, str], Any] = {
        ("torch._utils", "_rebuild_tensor_v2"): rebuild_tensor,
        ("torch._utils", "_rebuild_parameter"): rebuild_parameter,
        ("torch._utils", "_rebuild_parameter_with_state"): rebuild_parameter,
        ("torch", "Size"): tuple,
        ("torch", "device"): str,
    }
    allowed.update({("torch", name): StorageType(dtype) for name, dtype in STORAGE_DTYPES.items()})
    allowed.update({("torch", name): getattr(torch, name) for name in DTYPE_NAMES})
    return allowed


def _archive_prefix(path: Path, archive: zipfile.ZipFile) -> str:
    """The one top-level folder of a torch zip checkpoint; refuses unsafe or foreign member names."""
    prefixes = set()
    for name in archive.namelist():
        parts = PurePosixPath(name).parts
        if name.startswith("/") or "\\" in name or ".." in parts or not parts or ":" in parts[0]:
            raise WeightsError(f"{path}: unsafe member name {name!r} in the checkpoint's zip archive")
        prefixes.add(parts[0])
    if len(prefixes) != 1:
        raise WeightsError(f"{path}: not a PyTorch checkpoint (zip members under {len(prefixes)} top folders)")
    prefix = prefixes.pop()
    if f"{prefix}/data.pkl" not in archive.namelist():
        raise WeightsError(f"{path}: not a PyTorch checkpoint (no {prefix}/data.pkl in the zip archive)")
    return prefix


def _storage_loader(path: Path, archive: zipfile.ZipFile, prefix: str):
    """A `persistent_load` for torch's ('storage', type, key, location, numel) ids; each storage once."""
    loaded: dict[str, torch.Tensor] = {}

    def load(pid: Any) -> torch.Tensor:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"
                and isinstance(pid[1], StorageType) and isinstance(pid[2], str) and isinstance(pid[4], int)):
            raise WeightsError(f"{path}: unexpected persistent id {str(pid)[:80]!r}")
        _, kind, key, _, numel = pid
        if key not in loaded:
            loaded[key] = _read_storage(path, archive, f"{prefix}/data/{key}", kind.dtype, numel)
        elif loaded[key].dtype != kind.dtype:
            raise WeightsError(f"{path}: storage {key} is read as two dtypes")
        return loaded[key]

    return load


def _read_storage(path: Path, archive: zipfile.ZipFile, member: str, dtype: torch.dtype, numel: int) -> torch.Tensor:
    """Tensor[numel] of `dtype` from one stored zip member whose size must be exactly numel elements."""
    try:
        info = archive.getinfo(member)
    except KeyError:
        raise WeightsError(f"{path}: the checkpoint refers to a storage {member} that it does not hold") from None
    nbytes = numel * torch.empty(0, dtype=dtype).element_size()
    if info.compress_type != zipfile.ZIP_STORED or info.file_size != nbytes or numel < 0:
        raise WeightsError(f"{path}: storage {member} holds {info.file_size} bytes "
                           f"(compression {info.compress_type}), not {numel} x {dtype}")
    data = bytearray(archive.read(member))
    return torch.frombuffer(data, dtype=dtype) if data else torch.empty(0, dtype=dtype)


def read_torch_checkpoint(path: str | Path, stubs: bool = False) -> Any:
    """The object a `torch.save` zip file holds, tensors on the CPU, read without running its code.

    Args:
        path: A `.pt` / `.ckpt` file in PyTorch's zip format.
        stubs: Let classes of YOLOv5 checkpoints stand as inert `StubObject`s (see `safe_unpickle`).

    Raises:
        WeightsError: Missing, empty, truncated, legacy-format or hostile files, named with the reason.
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: checkpoint not found")
    if path.stat().st_size == 0:
        raise WeightsError(f"{path}: empty file")
    if not zipfile.is_zipfile(path):
        raise WeightsError(f"{path}: not a zip-format PyTorch checkpoint (corrupt or truncated, or a bare pickle "
                           f"or pre-1.6 legacy file, which are refused because reading them could run code; "
                           f"re-save it with torch.save in PyTorch >= 1.6)")
    try:
        with zipfile.ZipFile(path) as archive:
            prefix = _archive_prefix(path, archive)
            order = archive.read(f"{prefix}/byteorder").decode() if f"{prefix}/byteorder" in archive.namelist() \
                else "little"
            if order != sys.byteorder:
                raise WeightsError(f"{path}: {order}-endian tensors cannot be read on this {sys.byteorder}-endian "
                                   f"machine")
            pickle_bytes = archive.read(f"{prefix}/data.pkl")
            return restricted_loads(pickle_bytes, checkpoint_globals(), _storage_loader(path, archive, prefix),
                                    stubs=stubs)
    except WeightsError as err:
        message = str(err)
        raise WeightsError(message if message.startswith(str(path)) else f"{path}: {message}") from None
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, RuntimeError, UnicodeDecodeError) as err:
        raise WeightsError(f"{path}: corrupt or truncated checkpoint: {err}") from None
