"""Check records, the run's time budget, and running one section inside it.

A section is skipped (with its reason) when the budget has less left than the section needs, and
stopped by a timer when it runs past what is left; skipped checks are reported as skipped, never
as passed. Only the sections in `VERIFYING` decide the exit status.
"""

from __future__ import annotations

import _thread
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from typing import Any

#: Sections whose checks are correctness checks: a failure or an error makes the run exit non-zero.
VERIFYING = ("correctness", "training", "distributed")
STATUSES = ("pass", "fail", "skipped", "error", "measured")


@dataclass
class Check:
    """One check's outcome.

    Attributes:
        section: `correctness`, `training`, `distributed`, `speed` or `compile`.
        name: What was checked, e.g. `stream_fp16_vs_fp32`.
        status: `pass`, `fail`, `skipped` (with `reason`), `error` (`reason` holds the exception), or
            `measured` for the speed sections, which hold no pass/fail bound.
        numbers: What was measured (errors, counts, losses, frames/s).
        tolerance: The bound the numbers were held to, where there is one.
        seconds: Wall time of the check.
    """

    section: str
    name: str
    status: str
    numbers: dict[str, Any] = field(default_factory=dict)
    tolerance: float | None = None
    reason: str | None = None
    seconds: float | None = None

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class OutOfTime(Exception):
    """The section ran past the time left in the budget."""


class Budget:
    """Seconds the whole run may take, counted from construction."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self.start = time.monotonic()

    def left(self) -> float:
        return self.seconds - (time.monotonic() - self.start)

    @contextmanager
    def timer(self) -> Iterator[None]:
        """Raise `OutOfTime` inside the block when the budget runs out (main thread).

        A timer thread raises SIGALRM's Python handler in the main thread (`_thread.interrupt_main`); no
        OS signal is sent, because one delivered to a native runtime's worker thread (OpenVINO's, loaded
        by an earlier check or test in the same process) can crash the process.
        """
        def expire(signum: int, frame: object) -> None:
            raise OutOfTime(f"the time budget of {self.seconds:.0f} s ran out")

        previous = signal.signal(signal.SIGALRM, expire)
        timer = threading.Timer(max(self.left(), 0.001), _thread.interrupt_main, args=(signal.SIGALRM,))
        timer.daemon = True
        timer.start()
        try:
            yield
        finally:
            timer.cancel()
            signal.signal(signal.SIGALRM, previous)


class Recorder:
    """Collects checks as they finish, calling `on_change` after each (the report is rewritten then,
    so a run that is killed still leaves what it measured)."""

    def __init__(self, on_change: Callable[[list[Check]], None] = lambda checks: None) -> None:
        self.checks: list[Check] = []
        self.on_change = on_change

    def add(self, check: Check) -> Check:
        self.checks.append(check)
        self.on_change(self.checks)
        return check

    def failed(self) -> list[Check]:
        """Correctness checks that failed or raised."""
        return [c for c in self.checks if c.section in VERIFYING and c.status in ("fail", "error")]


def run_section(section: str, body: Callable[[Recorder], None], recorder: Recorder, budget: Budget,
                need_s: float) -> None:
    """Run `body(recorder)` unless the budget has less than `need_s` seconds left.

    An exception in `body` is recorded as an `error` check of the section (with the traceback's
    tail); running out of time as a `skipped` one, after the checks that finished.
    """
    if budget.left() < need_s:
        recorder.add(Check(section, "all", "skipped",
                           reason=f"needs about {need_s:.0f} s, {max(budget.left(), 0):.0f} s of the budget left"))
        return
    start = time.monotonic()
    try:
        with budget.timer():
            body(recorder)
    except OutOfTime as err:
        recorder.add(Check(section, "rest", "skipped", reason=str(err), seconds=round(time.monotonic() - start, 2)))
    except Exception as err:  # recorded with its traceback: the report must say what broke
        tail = "".join(traceback.format_exception(err)[-3:])[-1500:]
        recorder.add(Check(section, "unexpected", "error", reason=f"{type(err).__name__}: {err}\n{tail}",
                           seconds=round(time.monotonic() - start, 2)))


@contextmanager
def timed() -> Iterator[dict[str, float]]:
    """`with timed() as t:` ... then `t["seconds"]` is the block's wall time."""
    out: dict[str, float] = {}
    start = time.perf_counter()
    try:
        yield out
    finally:
        out["seconds"] = round(time.perf_counter() - start, 3)
