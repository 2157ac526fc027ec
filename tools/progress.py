"""Progress bars and pacing for the tools' long runs.

* :func:`progress` -- a rich progress bar on stderr (or nothing), counting items
  (``coopnav experiment``'s runs) or bytes (``coopnav replay``'s files);
* :func:`track_bytes` -- advances such a bar by the bytes a reader has consumed, every
  :data:`BYTES_STEP` or so (a rich update per tlog record would cost more than the record);
* :class:`Pacer` / :func:`paced` -- hand out timestamped records at ``speed`` times real
  time, or as fast as they come (``speed`` None: ``--speed max``).  The clock and the sleep
  are injected, so the pacing is tested without timing anything.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import nullcontext
from typing import TypeVar

T = TypeVar("T")

BYTES_STEP = 1 << 16
"""Bytes between two updates of a byte progress bar."""


def progress(enabled: bool, total: int, description: str, *, unit: str = "items"):
    """A context manager yielding ``advance(n=1)``: a rich bar on stderr when ``enabled``,
    a no-op otherwise.  ``unit="bytes"`` shows sizes and a transfer rate instead of
    ``done/total``."""
    if not enabled:
        return nullcontext(lambda n=1: None)
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        DownloadColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
        TransferSpeedColumn,
    )

    counts = (
        (DownloadColumn(), TransferSpeedColumn()) if unit == "bytes" else (MofNCompleteColumn(),)
    )

    class _Bar:
        def __enter__(self):
            self.p = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                *counts,
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self.p.__enter__()
            task = self.p.add_task(description, total=total)
            return lambda n=1: self.p.advance(task, n)

        def __exit__(self, *exc):
            return self.p.__exit__(*exc)

    return _Bar()


def track_bytes(
    items: Iterable[T],
    position: Callable[[], int],
    advance: Callable[[int], None],
    step: int = BYTES_STEP,
) -> Iterator[T]:
    """``items`` unchanged; ``advance`` gets the growth of ``position()`` (bytes read so
    far) every ``step`` bytes and once at the end."""
    done = 0
    for item in items:
        yield item
        pos = position()
        if pos - done >= step:
            advance(pos - done)
            done = pos
    pos = position()
    if pos > done:
        advance(pos - done)


def parse_speed(text: str) -> float | None:
    """``--speed``: a finite number > 0 (times real time) or ``max`` (None: no pacing)."""
    if text.strip().lower() == "max":
        return None
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"not a number or 'max': {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"must be a finite number > 0 or 'max': {text!r}")
    return v


class Pacer:
    """Waits so that a record stamped ``t_s`` is released ``(t_s - t_first) / speed`` after
    the first one was (by the clock ``clock``, sleeping with ``sleep``).  ``speed`` None
    never waits.  A stamp earlier than the last one releases at once (a log's time may
    step back); a stretch longer than ``max_gap_s`` of log time is skipped, not waited for
    (a logger that paused).  ``waited_s`` is the total sleep asked for."""

    def __init__(
        self,
        speed: float | None,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        max_gap_s: float = 5.0,
    ):
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be a finite number > 0 or None (got {speed!r})")
        self.speed = speed
        self.clock = clock
        self.sleep = sleep
        self.max_gap_s = float(max_gap_s)
        self.waited_s = 0.0
        self._t_log0: float | None = None
        self._t_wall0 = 0.0
        self._t_last = -math.inf

    def wait(self, t_s: float) -> None:
        if self.speed is None:
            return
        if self._t_log0 is None or t_s - self._t_last > self.max_gap_s:
            # start (or restart after a gap): this record goes now
            self._t_log0, self._t_wall0 = t_s, self.clock()
            self._t_last = t_s
            return
        if t_s <= self._t_last:
            return
        self._t_last = t_s
        due = self._t_wall0 + (t_s - self._t_log0) / self.speed
        lag = due - self.clock()
        if lag > 0:
            self.waited_s += lag
            self.sleep(lag)


def paced(records: Iterable[tuple[float, T]], pacer: Pacer) -> Iterator[tuple[float, T]]:
    """``(t_s, record)`` pairs released by ``pacer``."""
    wait = pacer.wait
    for rec in records:
        wait(rec[0])
        yield rec
