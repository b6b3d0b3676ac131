"""Read PyTorch `.pt` / `.ckpt` files without `torch.load`, so no unrestricted unpickler sees them.

Only PyTorch's zip format (the default of `torch.save` since PyTorch 1.6, and the format of every
YOLOv5 v6.0+ release) is read: a zip archive holding `<archive>/data.pkl`, the object pickle whose
persistent ids name tensor storages, and `<archive>/data/<key>`, each storage's raw bytes. The
legacy format (a bare pickle stream) and plain pickles are refused before any unpickling: they
cannot be read without handing user bytes to a general-purpose loader.

Memory is bounded by construction, before and while reading:

- the zip's central directory (parsed whole by `zipfile`) is at most `MAX_DIRECTORY_BYTES`, read
  from the end record before the archive is opened;
- every member is stored, not compressed (as `torch.save` writes them), with unique names, so
  nothing inflates;
- `data.pkl` is at most `MAX_PICKLE_BYTES` and is unpickled by `safe_unpickle.restricted_loads`;
- every storage is exactly `numel` elements long, read once into its own buffer;
- every tensor view lies inside its storage and repeats none of its elements (no stride 0 on a
  dimension longer than 1, no more elements than the storage holds), so copying it costs at most
  the storage.

So reading takes at most the file's size plus a fixed margin.
"""

from __future__ import annotations

import math
import struct
import sys
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

import torch

from ..errors import WeightsError, reading
from .safe_unpickle import MAX_DIMS, restricted_loads

#: Storage class names of PyTorch's persistent ids -> element dtype.
STORAGE_DTYPES = {
    "DoubleStorage": torch.float64, "FloatStorage": torch.float32, "HalfStorage": torch.float16,
    "BFloat16Storage": torch.bfloat16, "LongStorage": torch.int64, "IntStorage": torch.int32,
    "ShortStorage": torch.int16, "CharStorage": torch.int8, "ByteStorage": torch.uint8,
    "BoolStorage": torch.bool, "UntypedStorage": torch.uint8,
}
DTYPE_NAMES = ("float64", "float32", "float16", "bfloat16", "int64", "int32", "int16", "int8", "uint8", "bool")

#: Largest zip central directory read (a YOLOv5x or scale-x training checkpoint needs under 0.5 MB).
MAX_DIRECTORY_BYTES = 8 << 20
#: Largest object pickle read (scale-x training checkpoints hold about 0.4 MB).
MAX_PICKLE_BYTES = 4 << 20

_END_RECORD = b"PK\x05\x06"
_ZIP64_LOCATOR = b"PK\x06\x07"
_ZIP64_END_RECORD = b"PK\x06\x06"


class StorageType:
    """What `torch.<X>Storage` resolves to inside a checkpoint: just its element dtype."""

    def __init__(self, dtype: torch.dtype) -> None:
        self.dtype = dtype


class RepeatingView:
    """A tensor view that repeats elements of its storage, kept as its geometry and never materialised.

    YOLOv5 pickles the `anchor_grid` its `Detect` layer caches after an evaluation pass, an
    `expand`ed view with stride 0; it is no parameter or buffer, so an imported checkpoint may hold
    it as this record. Anything that needs a tensor refuses it.
    """

    def __init__(self, size: tuple[int, ...], stride: tuple[int, ...]) -> None:
        self.size, self.stride = size, stride

    def __repr__(self) -> str:
        return f"<repeating view {self.size} stride {self.stride}>"


def _geometry_ok(offset: Any, size: Any, stride: Any) -> bool:
    if not (isinstance(size, tuple) and isinstance(stride, tuple) and len(size) == len(stride) <= MAX_DIMS):
        return False
    return all(type(v) is int and 0 <= v < 2**62 for v in (offset, *size, *stride))


def tensor_rebuilder(repeating_views: bool):
    """`torch._utils._rebuild_tensor_v2`, bounded: a strided view of a flat storage tensor.

    Args:
        repeating_views: Return a `RepeatingView` for a view that repeats storage elements instead of
            refusing it (YOLOv5 files only).
    """

    def rebuild_tensor(storage: Any, offset: Any, size: Any, stride: Any, *_: Any) -> torch.Tensor | RepeatingView:
        if not isinstance(storage, torch.Tensor) or storage.dim() != 1:
            raise WeightsError("a tensor refers to something that is not a storage")
        if not _geometry_ok(offset, size, stride):
            raise WeightsError(f"invalid tensor geometry (offset, size and stride must be at most {MAX_DIMS} "
                               f"non-negative integers)")
        numel = math.prod(size)
        if numel == 0:
            return torch.empty(size, dtype=storage.dtype)
        if numel > storage.numel() or any(s == 0 and n > 1 for n, s in zip(size, stride, strict=True)):
            if repeating_views:
                return RepeatingView(size, stride)
            raise WeightsError(f"a tensor of size {size} repeats elements of its storage of {storage.numel()} "
                               f"(a stride of 0, or more elements than the storage holds)")
        last = offset + sum((n - 1) * s for n, s in zip(size, stride, strict=True))
        if last >= storage.numel():
            raise WeightsError(f"a tensor of size {size} reaches element {last} of a storage of {storage.numel()}")
        return storage.as_strided(size, stride, offset)

    return rebuild_tensor


def rebuild_parameter(data: Any, requires_grad: Any = False, hooks: Any = None, *_: Any) -> Any:
    """`torch._utils._rebuild_parameter(_with_state)`: the parameter's data (hooks are refused)."""
    if not isinstance(data, torch.Tensor | RepeatingView) or hooks:
        raise WeightsError("a parameter without tensor data, or with backward hooks")
    return data


def checkpoint_globals(repeating_views: bool = False) -> dict[tuple[str, str], Any]:
    """The globals a checkpoint pickle may name, each mapped to a bounded or inert object."""
    allowed: dict[tuple[str, str], Any] = {
        ("torch._utils", "_rebuild_tensor_v2"): tensor_rebuilder(repeating_views),
        ("torch._utils", "_rebuild_parameter"): rebuild_parameter,
        ("torch._utils", "_rebuild_parameter_with_state"): rebuild_parameter,
    }
    allowed.update({("torch", name): StorageType(dtype) for name, dtype in STORAGE_DTYPES.items()})
    allowed.update({("torch", name): getattr(torch, name) for name in DTYPE_NAMES})
    return allowed


def _central_directory_bytes(path: Path) -> int:
    """The size of the zip's central directory, from its end record (zip64 too), before opening it."""
    size = path.stat().st_size
    with open(path, "rb") as file:
        tail_start = max(0, size - (22 + 0xFFFF))
        file.seek(tail_start)
        tail = file.read()
        at = tail.rfind(_END_RECORD)
        if at < 0 or len(tail) - at < 22:
            raise WeightsError(f"{path}: no zip end record (corrupt or truncated)")
        directory = struct.unpack_from("<L", tail, at + 12)[0]
        locator = at - 20
        if directory == 0xFFFFFFFF and locator >= 0 and tail[locator:locator + 4] == _ZIP64_LOCATOR:
            file.seek(struct.unpack_from("<Q", tail, locator + 8)[0])
            record = file.read(56)
            if len(record) < 56 or record[:4] != _ZIP64_END_RECORD:
                raise WeightsError(f"{path}: corrupt zip64 end record")
            directory = struct.unpack_from("<Q", record, 40)[0]
    return directory


def _check_members(path: Path, archive: zipfile.ZipFile) -> None:
    """Refuse duplicate names and members that are compressed or claim more bytes than the file has."""
    infos = archive.infolist()
    if len({info.filename for info in infos}) != len(infos):
        raise WeightsError(f"{path}: the zip archive holds two members of one name")
    size = path.stat().st_size
    for info in infos:
        if info.compress_type != zipfile.ZIP_STORED or info.compress_size != info.file_size:
            raise WeightsError(f"{path}: member {info.filename[:80]!r} is compressed (method {info.compress_type}); "
                               f"torch.save stores every member uncompressed")
        if info.header_offset + info.file_size > size:
            raise WeightsError(f"{path}: member {info.filename[:80]!r} claims more bytes than the file holds")


def _archive_prefix(path: Path, archive: zipfile.ZipFile) -> str:
    """The one top-level folder of a torch zip checkpoint; refuses unsafe or foreign member names."""
    prefixes = set()
    for name in archive.namelist():
        parts = PurePosixPath(name).parts
        if name.startswith("/") or "\\" in name or ".." in parts or not parts or ":" in parts[0]:
            raise WeightsError(f"{path}: unsafe member name {name[:80]!r} in the checkpoint's zip archive")
        prefixes.add(parts[0])
    if len(prefixes) != 1:
        raise WeightsError(f"{path}: not a PyTorch checkpoint (zip members under {len(prefixes)} top folders)")
    prefix = prefixes.pop()
    if f"{prefix}/data.pkl" not in archive.NameToInfo:
        raise WeightsError(f"{path}: not a PyTorch checkpoint (no {prefix[:80]}/data.pkl in the zip archive)")
    return prefix


def _storage_loader(path: Path, archive: zipfile.ZipFile, prefix: str):
    """A `persistent_load` for torch's ('storage', type, key, location, numel) ids; each storage once."""
    loaded: dict[str, torch.Tensor] = {}

    def load(pid: Any) -> torch.Tensor:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"
                and isinstance(pid[1], StorageType) and isinstance(pid[2], str) and type(pid[4]) is int):
            raise WeightsError(f"{path}: unexpected persistent id (a {type(pid).__name__}, not a storage id)")
        _, kind, key, _, numel = pid
        if key not in loaded:
            loaded[key] = _read_storage(path, archive, f"{prefix}/data/{key}", kind.dtype, numel)
        elif loaded[key].dtype != kind.dtype:
            raise WeightsError(f"{path}: storage {key[:80]} is read as two dtypes")
        return loaded[key]

    return load


def _read_storage(path: Path, archive: zipfile.ZipFile, member: str, dtype: torch.dtype, numel: int) -> torch.Tensor:
    """Tensor[numel] of `dtype` from one stored zip member whose size must be exactly numel elements."""
    info = archive.NameToInfo.get(member)
    if info is None:
        raise WeightsError(f"{path}: the checkpoint refers to a storage {member[:120]} that it does not hold")
    nbytes = numel * torch.empty(0, dtype=dtype).element_size()
    if numel < 0 or info.file_size != nbytes:
        raise WeightsError(f"{path}: storage {member[:120]} holds {info.file_size} bytes, not {numel} x {dtype}")
    if nbytes == 0:
        return torch.empty(0, dtype=dtype)
    data = bytearray(nbytes)
    with archive.open(info) as file:
        if file.readinto(data) != nbytes:
            raise WeightsError(f"{path}: storage {member[:120]} is truncated")
    return torch.frombuffer(data, dtype=dtype)


def read_torch_checkpoint(path: str | Path, stubs: bool = False) -> Any:
    """The object a `torch.save` zip file holds, tensors on the CPU, read without running its code.

    Args:
        path: A `.pt` / `.ckpt` file in PyTorch's zip format.
        stubs: Let classes of YOLOv5 checkpoints stand as inert `StubObject`s (see `safe_unpickle`),
            and views that repeat storage elements as `RepeatingView`s.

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
    with reading(path, WeightsError, "checkpoint"):
        if _central_directory_bytes(path) > MAX_DIRECTORY_BYTES:
            raise WeightsError(f"{path}: the zip directory is over {MAX_DIRECTORY_BYTES >> 20} MB")
        with zipfile.ZipFile(path) as archive:
            _check_members(path, archive)
            prefix = _archive_prefix(path, archive)
            order_info = archive.NameToInfo.get(f"{prefix}/byteorder")
            order = archive.read(order_info)[:16].decode() if order_info is not None else "little"
            if order != sys.byteorder:
                raise WeightsError(f"{path}: {order!r}-endian tensors cannot be read on this {sys.byteorder}-endian "
                                   f"machine")
            pickle_info = archive.NameToInfo[f"{prefix}/data.pkl"]
            if pickle_info.file_size > MAX_PICKLE_BYTES:
                raise WeightsError(f"{path}: data.pkl is {pickle_info.file_size >> 20} MB, over the "
                                   f"{MAX_PICKLE_BYTES >> 20} MB a checkpoint's object pickle may hold")
            return restricted_loads(archive.read(pickle_info), checkpoint_globals(repeating_views=stubs),
                                    _storage_loader(path, archive, prefix), stubs=stubs)
