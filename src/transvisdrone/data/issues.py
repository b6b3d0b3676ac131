"""Collects data errors: raise at the first one, or skip the bad item and count it."""

from __future__ import annotations

import warnings

from ..errors import DataError


class Issues:
    """Either raises every reported `DataError` (`on_error="raise"`) or records it (`"skip"`).

    Loaders report an error for the smallest item that can be dropped (a box, a frame's labels,
    a whole video) and carry on only when skipping.
    """

    def __init__(self, on_error: str = "raise") -> None:
        self.skip = on_error == "skip"
        self.messages: list[str] = []

    def report(self, error: DataError) -> None:
        """Raise `error`, or record it when skipping."""
        if not self.skip:
            raise error
        self.messages.append(str(error))

    def __len__(self) -> int:
        return len(self.messages)

    def warn(self) -> None:
        """One warning with the number of skipped items and the first few messages."""
        if self.messages:
            shown = "; ".join(self.messages[:3])
            more = f" (and {len(self.messages) - 3} more)" if len(self.messages) > 3 else ""
            warnings.warn(f"skipped {len(self.messages)} bad data item(s): {shown}{more}", stacklevel=2)
