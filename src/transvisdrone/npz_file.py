"""Reading `.npz` archives a user may have received (crop sets), bounded by what the archive declares.

`np.load` trusts each member's header: a header may claim a shape of 10^13 elements, and a
deflated member may inflate to anything. Here every member is checked first: at most a few
members of unique names, their declared sizes within `json_file.check_expansion`'s bound of the
file's own size, a plain numeric or text dtype (never objects, so never pickle), and a header
shape whose bytes are exactly the member's declared data. Only then is each array read, into an
array of that size.
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import DataError, reading
from .json_file import check_expansion

#: Most members an archive may hold.
MAX_MEMBERS = 64
#: dtype kinds accepted: bool, signed and unsigned integers, floats, text.
PLAIN_KINDS = "biufU"
MAX_HEADER_BYTES = 10_000


def _check_header(path: Path, archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """Refuse a member whose header is not a plain dtype and shape exactly filling the member."""
    with archive.open(info) as file:
        major, _ = np.lib.format.read_magic(file)
        read_header = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
        shape, _, dtype = read_header(file, max_header_size=MAX_HEADER_BYTES)
        header_bytes = file.tell()
    if dtype.hasobject or dtype.kind not in PLAIN_KINDS or dtype.fields is not None:
        raise DataError(f"{path}: array {info.filename[:80]!r} has dtype {str(dtype)[:40]}, not plain numbers or text")
    if math.prod(shape) * dtype.itemsize != info.file_size - header_bytes:
        raise DataError(f"{path}: array {info.filename[:80]!r} claims shape {shape} of {dtype}, which does not fit "
                        f"its {info.file_size - header_bytes} bytes")


def read_npz(path: str | Path, names: Sequence[str], what: str) -> dict[str, np.ndarray]:
    """The arrays `names` of the `.npz` file `path`, each checked before it is read (see the module).

    Args:
        what: What the file is, for errors ("crop set").

    Raises:
        DataError: A missing file, one that is not an `.npz` archive, a missing array, or any of the
            checks above, named with the file.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such {what} file")
    if not zipfile.is_zipfile(path):
        raise DataError(f"{path}: not a {what} (not an .npz archive)")
    with reading(path, DataError, what), zipfile.ZipFile(path) as archive:
        infos = archive.infolist()
        if len(infos) > MAX_MEMBERS or len({info.filename for info in infos}) != len(infos):
            raise DataError(f"{path}: not a {what} (over {MAX_MEMBERS} members, or two of one name)")
        check_expansion(path, sum(info.file_size for info in infos))
        arrays = {}
        for name in names:
            info = archive.NameToInfo.get(f"{name}.npy")
            if info is None:
                raise DataError(f"{path}: not a {what} (no array {name!r})")
            _check_header(path, archive, info)
            with archive.open(info) as file:
                arrays[name] = np.lib.format.read_array(file, allow_pickle=False, max_header_size=MAX_HEADER_BYTES)
        return arrays
