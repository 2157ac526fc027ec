"""Reading logs robustly: what kind of log a file is, and a tlog's records.

A tlog (MAVProxy's format, :mod:`coopnav_mav.link.tlog`) is a sequence of records, each an
8-byte big-endian UNIX time in microseconds followed by one MAVLink 1 or 2 frame whose own
header gives its length.  There is no record length and no record marker, so a reader that
trusts the bytes loses its place at the first corrupt record.  :class:`TlogReader` accepts a
record at offset ``i`` only when

* its timestamp lies in [2000, 2100) and within :data:`MAX_TIME_JUMP_S` of the last good
  record's (as pymavlink's ``scan_timestamp``), and
* a whole frame follows (magic ``FE``/``FD``, known MAVLink 2 incompatibility flags, the
  length its header states) whose CRC-16/MCRF4XX with the message's ``CRC_EXTRA`` matches
  (our dialect and ardupilotmega, :func:`coopnav_mav.link.logformats.message_table`).  A
  frame of an id neither dialect defines cannot be checked; it is accepted (counted
  ``unknown_id``) only where the next record starts right after it or the file ends.

Anything else starts a *bad chunk*: the reader scans forward, magic byte by magic byte, for
the next offset that passes the CRC test, and counts the chunk and its bytes.  Bytes after
the last whole record that no record follows (a log cut by a killed process: mid-timestamp
or mid-frame) end the iteration cleanly and are counted ``torn_tail_bytes``.  Signatures
are not verified here (no key); the replay's :class:`~coopnav_mav.link.framing.FrameParser`
does that with ``--signing-key``.

:func:`detect_format` names a file by its content, not its extension: a tlog, an ArduPilot
DataFlash ``.bin`` (header ``A3 95`` + FMT), a raw MAVLink byte stream without timestamps,
text, or unknown; missing, unreadable, empty files and directories raise :class:`LogError`
(one line, for exit code 2).
"""

from __future__ import annotations

import mmap
import os
import struct
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from coopnav_mav.link.framing import (
    HEADER_LEN_V1,
    HEADER_LEN_V2,
    MAGIC_V1,
    MAGIC_V2,
    crc16,
)
from coopnav_mav.link.logformats import DATAFLASH_HEAD, MessageDef, message_table
from coopnav_mav.link.signing import IFLAG_SIGNED, SIGNATURE_LEN

TLOG = "tlog"
DATAFLASH = "dataflash"
FORMAT_NAMES = {
    TLOG: "MAVLink telemetry log (tlog)",
    DATAFLASH: "ArduPilot DataFlash log (.bin)",
}

TS_LEN = 8
MIN_T_US = 946_684_800 * 10**6  # 2000-01-01: an earlier "timestamp" is misaligned bytes
MAX_T_US = 4_102_444_800 * 10**6  # 2100-01-01
MAX_TIME_JUMP_S = 3 * 86400.0
"""A record more than this away from the last good one is not a record (pymavlink's test)."""
SNIFF_BYTES = 1 << 20
"""How far into a file :func:`detect_format` looks for a first whole record."""

_TS = struct.Struct(">Q")
_EXTRA = tuple(bytes((i,)) for i in range(256))
_MAX_JUMP_US = int(MAX_TIME_JUMP_S * 1e6)
UNKNOWN_ID = -2


class LogError(Exception):
    """A file that is no readable log (missing, a directory, unreadable, empty, unknown
    format): its message is one line naming the file."""


@dataclass(slots=True)
class ReadStats:
    """What a :class:`TlogReader` has seen so far (updated as it iterates).

    ``pos_bytes`` is how far it has read (for progress bars); ``bad_crc_ids`` counts the
    message ids of well-formed frames whose CRC failed where a bad chunk started (a
    different message definition, or corruption inside a frame)."""

    size_bytes: int = 0
    pos_bytes: int = 0
    records: int = 0
    v1: int = 0
    v2: int = 0
    signed: int = 0
    unknown_id: int = 0
    bad_chunks: int = 0
    bad_bytes: int = 0
    torn_tail_bytes: int = 0
    bad_crc_ids: Counter = field(default_factory=Counter)


class TlogReader:
    """Iterates ``(t_unix_s, frame)`` over a tlog's whole, checked records (module
    docstring); ``stats`` fills in as it goes.  ``t_unix_s`` is the record's microseconds
    times 1e-6 (``round(t_unix_s * 1e6)`` gives them back exactly until the year 2255).

    ``table`` maps msgid -> :class:`MessageDef` (default: ours + ardupilotmega).  The file
    is memory-mapped, not read into memory; each iteration maps it afresh."""

    def __init__(self, path: str | Path, table: Mapping[int, MessageDef] | None = None):
        self.path = Path(path)
        self.table = message_table() if table is None else table
        self._crc = {k: _EXTRA[d.crc_extra] for k, d in self.table.items()}
        self.stats = ReadStats()

    def __iter__(self) -> Iterator[tuple[float, bytes]]:
        self.stats = st = ReadStats()
        with open(self.path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            st.size_bytes = size
            if size == 0:
                return
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                yield from self._records(buf, size, st)

    def _records(self, buf, n: int, st: ReadStats) -> Iterator[tuple[float, bytes]]:
        frame_at = self._frame_at
        i = 0
        last_us: int | None = None
        while i < n:
            flen = frame_at(buf, i, n, last_us, False)
            if flen <= 0:
                if flen < 0:  # a well-formed frame with a failed CRC: note its id
                    st.bad_crc_ids[_msgid(buf, i + TS_LEN)] += 1
                j = self._resync(buf, i + 1, n, last_us)
                if j < 0:
                    st.torn_tail_bytes = n - i
                    st.pos_bytes = n
                    return
                st.bad_chunks += 1
                st.bad_bytes += j - i
                i = j
                continue
            (last_us,) = _TS.unpack_from(buf, i)
            end = i + TS_LEN + flen
            frame = buf[i + TS_LEN : end]
            if frame[0] == MAGIC_V2:
                st.v2 += 1
                if frame[2] & IFLAG_SIGNED:
                    st.signed += 1
            else:
                st.v1 += 1
            st.records += 1
            st.pos_bytes = end
            i = end
            yield last_us * 1e-6, frame

    def _frame_at(self, buf, i: int, n: int, last_us: int | None, strict: bool) -> int:
        """Length of the frame of a whole record at ``i`` (0: none there; -1: a well-formed
        frame of a known id whose CRC fails).  ``strict``: unknown ids are refused."""
        p = i + TS_LEN
        if p + 3 > n:
            return 0
        (ts,) = _TS.unpack_from(buf, i)
        if not MIN_T_US <= ts < MAX_T_US or (
            last_us is not None and abs(ts - last_us) > _MAX_JUMP_US
        ):
            return 0
        flen = self._frame_len(buf, p, n)
        if flen != UNKNOWN_ID:
            return flen
        if strict:
            return 0
        nxt = p + _stated_len(buf, p)
        if (
            nxt == n
            or self._frame_at(buf, nxt, n, ts, True) > 0
            or _looks_like_record(buf, nxt, n, ts)
        ):
            self.stats.unknown_id += 1
            return nxt - p
        return 0

    def _frame_len(self, buf, p: int, n: int) -> int:
        """Length of a whole CRC-checked frame at ``p``; 0 if there is none, -1 if its CRC
        fails, :data:`UNKNOWN_ID` if it is whole but of an id the table does not hold."""
        flen = _stated_len(buf, p)
        if flen <= 0 or p + flen > n:
            return 0
        if buf[p] == MAGIC_V2:
            msgid = buf[p + 7] | (buf[p + 8] << 8) | (buf[p + 9] << 16)
            body_end = p + HEADER_LEN_V2 + buf[p + 1]
        else:
            msgid = buf[p + 5]
            body_end = p + HEADER_LEN_V1 + buf[p + 1]
        extra = self._crc.get(msgid)
        if extra is None:
            return UNKNOWN_ID
        crc = crc16(extra, crc16(buf[p + 1 : body_end]))
        return flen if crc == (buf[body_end] | (buf[body_end + 1] << 8)) else -1

    def _resync(self, buf, start: int, n: int, last_us: int | None) -> int:
        """Offset of the next record at or after ``start`` that passes the CRC test, or -1."""
        p = start + TS_LEN
        frame_at = self._frame_at
        while True:
            a = buf.find(b"\xfd", p)
            b = buf.find(b"\xfe", p)
            q = a if b < 0 or 0 <= a < b else b
            if q < 0:
                return -1
            if frame_at(buf, q - TS_LEN, n, last_us, True) > 0:
                return q - TS_LEN
            p = q + 1


def _stated_len(buf, p: int) -> int:
    """Length the frame header at ``p`` states (0: no magic byte or MAVLink 2 flags we do
    not know; the bytes may run past the end of ``buf``)."""
    if p + 3 > len(buf):
        return 0
    magic = buf[p]
    if magic == MAGIC_V2:
        flags = buf[p + 2]
        if flags & ~IFLAG_SIGNED:
            return 0
        return HEADER_LEN_V2 + buf[p + 1] + 2 + (SIGNATURE_LEN if flags & IFLAG_SIGNED else 0)
    if magic == MAGIC_V1:
        return HEADER_LEN_V1 + buf[p + 1] + 2
    return 0


def _msgid(buf, p: int) -> int:
    if buf[p] == MAGIC_V2:
        return buf[p + 7] | (buf[p + 8] << 8) | (buf[p + 9] << 16)
    return buf[p + 5]


def _looks_like_record(buf, i: int, n: int, last_us: int) -> bool:
    """A plausible timestamp and a magic byte at ``i`` (for frames of unknown ids)."""
    if i + TS_LEN >= n:
        return False
    (ts,) = _TS.unpack_from(buf, i)
    return abs(ts - last_us) <= _MAX_JUMP_US and buf[i + TS_LEN] in (MAGIC_V1, MAGIC_V2)


def frame_header(frame: bytes) -> tuple[int, int, int, int]:
    """``(mavlink version 1|2, msgid, sysid, compid)`` of a whole frame."""
    if frame[0] == MAGIC_V2:
        return 2, frame[7] | (frame[8] << 8) | (frame[9] << 16), frame[5], frame[6]
    return 1, frame[5], frame[3], frame[4]


def frame_payload(frame: bytes) -> bytes:
    """The payload as sent (MAVLink 2: trailing zeros may be stripped)."""
    hlen = HEADER_LEN_V2 if frame[0] == MAGIC_V2 else HEADER_LEN_V1
    return frame[hlen : hlen + frame[1]]


# ------------------------------------------------------------------------------- formats


def _open_check(path: Path) -> int:
    """Size of a readable regular file, or :class:`LogError` saying why it is not one."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if path.is_dir():
        raise LogError(f"{path}: is a directory, not a log")
    if not path.is_file():
        raise LogError(f"{path}: not a regular file")
    if not os.access(path, os.R_OK):
        raise LogError(f"{path}: cannot read it (permission denied)")
    if st.st_size == 0:
        raise LogError(f"{path}: the file is empty")
    return st.st_size


def detect_format(path: str | Path) -> str:
    """:data:`TLOG` or :data:`DATAFLASH` by the file's content; :class:`LogError` otherwise
    (with what the file seems to be: raw MAVLink without timestamps, text, too short)."""
    path = Path(path)
    size = _open_check(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(SNIFF_BYTES)
    except OSError as exc:
        raise LogError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if head.startswith(DATAFLASH_HEAD):
        return DATAFLASH
    reader = TlogReader(path)
    if reader._resync(head, 0, len(head), None) >= 0:
        return TLOG
    if _has_bare_frames(reader, head):
        raise LogError(
            f"{path}: a raw MAVLink byte stream without tlog timestamps (not supported: "
            "record a .tlog, e.g. with coopnav run --tlog or MAVProxy)"
        )
    if _is_text(head):
        raise LogError(f"{path}: a text file, not a tlog or a DataFlash .bin")
    if size < TS_LEN + HEADER_LEN_V1 + 2:
        raise LogError(f"{path}: too short to hold one tlog record ({size} bytes)")
    raise LogError(
        f"{path}: unknown format: no whole MAVLink tlog record in its first "
        f"{min(size, SNIFF_BYTES)} bytes, and not an ArduPilot DataFlash .bin"
    )


def _has_bare_frames(reader: TlogReader, head: bytes) -> bool:
    """Two CRC-valid frames back to back without timestamps: a raw ``.mavlink`` capture."""
    n = len(head)
    for j in range(min(n, 4096)):
        flen = reader._frame_len(head, j, n)
        if flen > 0:
            return reader._frame_len(head, j + flen, n) > 0
    return False


def _is_text(head: bytes) -> bool:
    sample = head[:4096]
    try:
        text = sample.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return sum(c.isprintable() or c in "\r\n\t" for c in text) >= 0.95 * len(text)


def file_size(path: str | Path) -> int:
    """Size in bytes of a readable log file (:class:`LogError` as :func:`detect_format`)."""
    return _open_check(Path(path))
