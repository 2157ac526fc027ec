"""Telemetry logs in MAVProxy's ``.tlog`` format: each record is an 8-byte big-endian UNIX
timestamp in microseconds followed by one raw MAVLink frame (no length field; the frame's
own header gives its length).  pymavlink's ``mavutil.mavlink_connection("x.tlog")`` and
MAVProxy's tools read it.

The writer flushes at least every ``flush_interval_s`` from a daemon thread, so a process
that is killed (SIGKILL included) leaves a log whose every complete record is readable;
the reader stops cleanly at a torn final record.
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from coopnav_mav.link.signing import IFLAG_SIGNED, SIGNATURE_LEN

_TS = struct.Struct(">Q")
_MIN_US = 946684800 * 10**6  # 2000-01-01: an earlier timestamp marks a misaligned record
_MAX_US = 4102444800 * 10**6  # 2100-01-01


class TlogWriter:
    """Append MAVLink frames with their time of receipt/transmission."""

    def __init__(self, path: str | Path, flush_interval_s: float = 0.5, append: bool = False):
        self.path = Path(path)
        self._f = open(self.path, "ab" if append else "wb")  # noqa: SIM115 - closed in close()
        self._lock = threading.Lock()
        self._dirty = False
        self._closed = False
        self.records = 0
        self._stop = threading.Event()
        self._interval = float(flush_interval_s)
        self._thread = threading.Thread(target=self._flusher, name="tlog-flush", daemon=True)
        self._thread.start()

    def write(self, frame: bytes, t_unix_us: int | None = None) -> None:
        ts = time.time_ns() // 1000 if t_unix_us is None else int(t_unix_us)
        with self._lock:
            if self._closed:
                return
            self._f.write(_TS.pack(ts) + frame)
            self._dirty = True
            self.records += 1

    def flush(self) -> None:
        with self._lock:
            if not self._closed and self._dirty:
                self._f.flush()
                self._dirty = False

    def _flusher(self) -> None:
        while not self._stop.wait(self._interval):
            self.flush()

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._f.flush()
            self._f.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _frame_len(buf: bytes, i: int) -> int:
    """Length of the MAVLink frame starting at ``buf[i]`` (0 if no magic there)."""
    magic = buf[i]
    if magic == 0xFD:
        if len(buf) - i < 3:
            return -1
        return 12 + buf[i + 1] + (SIGNATURE_LEN if buf[i + 2] & IFLAG_SIGNED else 0)
    if magic == 0xFE:
        if len(buf) - i < 2:
            return -1
        return 8 + buf[i + 1]
    return 0


def iter_tlog(path: str | Path) -> Iterator[tuple[int, bytes]]:
    """``(t_unix_us, frame_bytes)`` for each record.  A record whose frame has no magic byte
    (a corrupt stretch) is skipped byte by byte until records line up again; a torn final
    record ends the iteration."""
    buf = Path(path).read_bytes()
    n = len(buf)
    i = 0
    while i + 9 <= n:
        (ts,) = _TS.unpack_from(buf, i)
        flen = _frame_len(buf, i + 8)
        if flen < 0:
            return
        if flen == 0 or not _MIN_US <= ts <= _MAX_US:
            i += 1
            continue
        end = i + 8 + flen
        if end > n:
            return
        yield ts, buf[i + 8 : end]
        i = end
