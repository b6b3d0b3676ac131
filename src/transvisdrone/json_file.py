"""Reading JSON a user may have received (files, `.gz` files, metadata strings), bounded.

Every parse goes through `parse_json`, which refuses what Python's own parser would turn into a
deep recursion or a slow, over-long number before any caller sees it. NaN and Infinity are read as
floats, as Python writes them (AOT ground truth holds NaN ranges); each reader checks its values.
`read_json` adds the file's boundary: whatever goes wrong, one `DataError` naming it.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

from .errors import DataError, InputLimitError, reading

#: A compressed file may expand to at most this many bytes plus `MAX_EXPANSION` times its own size:
#: JSON and crop arrays compress 2-30x, a decompression bomb thousands of times.
EXPANSION_ALLOWANCE = 64 << 20
MAX_EXPANSION = 100

#: Deepest nesting of arrays and objects accepted (this package's files nest at most 6 deep).
MAX_DEPTH = 64
#: Longest number accepted, in characters (an int64 has 20, a float's shortest repr at most 24).
MAX_NUMBER_CHARS = 40
#: Parsed, a JSON text becomes Python objects: bytes per object (`{`), array (`[`), value (`,`) and
#: key (`:`; the parser shares repeated keys), an upper estimate. A text whose estimate exceeds
#: `MAX_OBJECT_FACTOR` times its length (plus `OBJECT_ALLOWANCE`) is refused before parsing;
#: predictions and AOT files estimate 5-11 times.
OBJECT_COST = {"{": 280, "[": 96, ",": 56, ":": 8}
MAX_OBJECT_FACTOR = 24
OBJECT_ALLOWANCE = 32 << 20


def check_expansion(path: Path, decompressed_bytes: int) -> None:
    """Refuse a compressed `path` that (so far) expands to more than the bound above (DataError)."""
    limit = EXPANSION_ALLOWANCE + MAX_EXPANSION * path.stat().st_size
    if decompressed_bytes > limit:
        raise DataError(f"{path}: decompresses to more than {limit >> 20} MB, over {MAX_EXPANSION} times its "
                        f"own size (a decompression bomb?)")


def _number(text: str, convert: type) -> int | float:
    if len(text) > MAX_NUMBER_CHARS:
        raise InputLimitError(f"a number of {len(text)} characters (at most {MAX_NUMBER_CHARS})")
    return convert(text)


def _check_density(text: str | bytes) -> None:
    """Refuse a text that would parse into far more objects than its length suggests (`[[],[],...]`)."""
    # characters inside strings count too: an overestimate
    counts = {c: text.count(c.encode() if isinstance(text, bytes) else c) for c in OBJECT_COST}
    estimate = sum(OBJECT_COST[c] * n for c, n in counts.items())
    if estimate > MAX_OBJECT_FACTOR * len(text) + OBJECT_ALLOWANCE:
        raise InputLimitError(f"{counts['{'] + counts['[']} objects and arrays in {len(text)} characters would parse "
                              f"into about {estimate >> 20} MB, over {MAX_OBJECT_FACTOR} times the text")


def _check_depth(document: object) -> None:
    """Refuse nesting deeper than `MAX_DEPTH` (iteratively: the check itself never recurses)."""
    stack = [(document, 1)]
    while stack:
        value, depth = stack.pop()
        children = value.values() if isinstance(value, dict) else value if isinstance(value, list) else ()
        for child in children:
            if isinstance(child, dict | list):
                if depth + 1 > MAX_DEPTH:
                    raise InputLimitError(f"nested more than {MAX_DEPTH} levels deep")
                stack.append((child, depth + 1))


def parse_json(text: str | bytes) -> object:
    """The JSON document `text`, within the bounds above.

    Raises:
        InputLimitError: Invalid JSON (with line and column), nesting beyond `MAX_DEPTH`, a number
            longer than `MAX_NUMBER_CHARS`, or more objects than `_check_density` allows.
    """
    _check_density(text)
    try:
        document = json.loads(text, parse_int=lambda s: _number(s, int), parse_float=lambda s: _number(s, float))
    except json.JSONDecodeError as err:
        raise InputLimitError(f"not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})") from None
    except RecursionError:
        raise InputLimitError(f"nested more than {MAX_DEPTH} levels deep") from None
    _check_depth(document)
    return document


def _read_gzip(path: Path) -> bytes:
    chunks, total = [], 0
    with gzip.open(path, "rb") as file:
        while chunk := file.read(1 << 20):
            total += len(chunk)
            check_expansion(path, total)
            chunks.append(chunk)
    return b"".join(chunks)


def read_json(path: str | Path, what: str) -> object:
    """The JSON document in `path` (gzip-compressed when the name ends in `.gz`), via `parse_json`.

    Args:
        what: What the file is, for errors ("predictions", "ground-truth").

    Raises:
        DataError: A missing, unreadable, over-large or invalid file, named with the reason.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such {what} file")
    with reading(path, DataError, f"{what} JSON"):
        data = _read_gzip(path) if path.suffix == ".gz" else path.read_bytes()
        return parse_json(data.decode("utf-8"))
