"""Exceptions for bad user input, and the boundary that turns any failure of a file reader into one.

The CLI prints a `TransVisDroneError` as one line and exits with code 2.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: Longest quote of an underlying error in a message (a hostile value can make that text huge).
MAX_QUOTE = 300


class TransVisDroneError(Exception):
    """Base class: an error the user can fix (bad file, bad option, bad data)."""


class ConfigError(TransVisDroneError, ValueError):
    """A configuration value is missing, unknown or out of range."""


class WeightsError(TransVisDroneError):
    """A weights or checkpoint file is missing, corrupt, truncated or of a foreign format."""


class DataError(TransVisDroneError):
    """A dataset, video, frame folder or label file is missing or malformed."""


class InputLimitError(ValueError):
    """A value that is well-formed but beyond a reader's stated bound (nesting, size, count)."""


def one_line(text: str, limit: int = MAX_QUOTE) -> str:
    """`text` on one line, cut to `limit` characters."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


@contextmanager
def reading(path: str | Path, error: type[TransVisDroneError], what: str) -> Iterator[None]:
    """The one boundary of a reader of a file a user may have received from anyone.

    Inside it, a `TransVisDroneError` keeps its type and gains the file's name; any other exception
    (a corrupt stream, an exhausted recursion or memory limit, a type a hostile file smuggled in)
    becomes one `error` naming the file, never a traceback.

    Args:
        path: The file being read.
        error: The error type for failures that are not already ours.
        what: What the file is, for the message ("checkpoint", "predictions JSON").
    """
    try:
        yield
    except TransVisDroneError as err:
        text = one_line(str(err), 4 * MAX_QUOTE)
        raise type(err)(text if text.startswith(str(path)) else f"{path}: {text}") from None
    except InputLimitError as err:
        raise error(f"{path}: {one_line(str(err))}") from None
    except Exception as err:  # noqa: BLE001 - the boundary: any failure here is the file's, said in one line
        raise error(f"{path}: unreadable {what} ({type(err).__name__}: {one_line(str(err))})") from None
