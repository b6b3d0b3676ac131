"""Reading a user's JSON file (plain or `.gz`), bounded and with errors that name the file."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

from .errors import DataError

#: A compressed file may expand to at most this many bytes plus `MAX_EXPANSION` times its own size:
#: JSON and crop arrays compress 2-30x, a decompression bomb thousands of times.
EXPANSION_ALLOWANCE = 64 << 20
MAX_EXPANSION = 100


def check_expansion(path: Path, decompressed_bytes: int) -> None:
    """Refuse a compressed `path` that (so far) expands to more than the bound above (DataError)."""
    limit = EXPANSION_ALLOWANCE + MAX_EXPANSION * path.stat().st_size
    if decompressed_bytes > limit:
        raise DataError(f"{path}: decompresses to more than {limit >> 20} MB, over {MAX_EXPANSION} times its "
                        f"own size (a decompression bomb?)")


def _read_gzip(path: Path) -> bytes:
    chunks, total = [], 0
    with gzip.open(path, "rb") as file:
        while chunk := file.read(1 << 20):
            total += len(chunk)
            check_expansion(path, total)
            chunks.append(chunk)
    return b"".join(chunks)


def read_json(path: str | Path, what: str) -> object:
    """The JSON document in `path` (gzip-compressed when the name ends in `.gz`).

    Args:
        what: What the file is, for errors ("predictions", "ground-truth").

    Raises:
        DataError: A missing, unreadable, over-large or invalid file, named with the reason.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such {what} file")
    try:
        data = _read_gzip(path) if path.suffix == ".gz" else path.read_bytes()
        return json.loads(data.decode("utf-8"))
    except json.JSONDecodeError as err:
        raise DataError(f"{path}: not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})") from None
    except RecursionError:
        raise DataError(f"{path}: JSON nested too deeply to read") from None
    except (OSError, EOFError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: cannot be read ({err})") from None
