"""What pymavlink knows about logs that are not our own (for the replay tool's readers).

The replay tool reads tlog records itself (``tools/logread.py``, on :mod:`framing`'s CRC);
what it needs from pymavlink stays here, in the one layer that imports it:

* :func:`message_table` -- ``{msgid: MessageDef(name, crc_extra)}`` of every message our
  dialect (common + development + coopnav) or ArduPilot's ``ardupilotmega`` defines, so a
  foreign log's frames are CRC-checked and named (the two agree on every shared id; a test
  holds it);
* :func:`heartbeat_kind` -- "ArduPilot quadrotor" from a HEARTBEAT payload's type/autopilot;
* :func:`pymavlink_tlog_count` -- pymavlink's own tlog parse (``mavutil.mavlink_connection``
  with its default dialect, as a user of pymavlink gets it): the baseline of the replay
  benchmark and the reference for "bad chunks as pymavlink counts them" (BAD_DATA);
* :func:`read_dataflash` -- an ArduPilot DataFlash ``.bin`` through pymavlink's
  ``DFReader_binary``: message types, counts, time span, firmware string.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import sys
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType, ModuleType

DATAFLASH_HEAD = b"\xa3\x95\x80"
"""A DataFlash ``.bin`` starts with a FMT message: header bytes A3 95, type 0x80."""


@dataclass(frozen=True, slots=True)
class MessageDef:
    name: str
    crc_extra: int


def _ardupilotmega() -> ModuleType:
    # imported directly (not through mavutil.set_dialect): no global dialect is changed
    from pymavlink.dialects.v20 import ardupilotmega

    return ardupilotmega


@functools.cache
def message_table() -> MappingProxyType:
    """``{msgid: MessageDef}``: our dialect's messages, then ardupilotmega's for the ids ours
    does not define."""
    from coopnav_mav.link import dialect

    out: dict[int, MessageDef] = {}
    for mod in (dialect.load(), _ardupilotmega()):
        for msgid, cls in mod.mavlink_map.items():
            out.setdefault(msgid, MessageDef(cls.msgname, cls.crc_extra))
    return MappingProxyType(out)


def conflicting_ids() -> list[int]:
    """Ids whose name or CRC_EXTRA differs between our dialect and ardupilotmega."""
    from coopnav_mav.link import dialect

    ours, apm = dialect.load().mavlink_map, _ardupilotmega().mavlink_map
    return sorted(
        k
        for k in ours.keys() & apm.keys()
        if (ours[k].msgname, ours[k].crc_extra) != (apm[k].msgname, apm[k].crc_extra)
    )


def _enum_name(enum: str, value: int, prefix: str) -> str:
    entry = _ardupilotmega().enums.get(enum, {}).get(value)
    if entry is None:
        return f"{enum.lower()} {value}"
    return entry.name.removeprefix(prefix).lower().replace("_", " ")


def heartbeat_kind(payload: bytes) -> str:
    """``"ardupilotmega quadrotor"`` from a HEARTBEAT payload (type at byte 4, autopilot at
    byte 5; a truncated MAVLink 2 payload reads as zeros)."""
    p = bytes(payload[:6]).ljust(6, b"\0")
    mav_type = _enum_name("MAV_TYPE", p[4], "MAV_TYPE_")
    autopilot = _enum_name("MAV_AUTOPILOT", p[5], "MAV_AUTOPILOT_")
    return mav_type if autopilot == "invalid" else f"{autopilot} {mav_type}"


def pymavlink_tlog_count(path: str | Path) -> Counter:
    """Messages by type (``BAD_DATA`` included) as pymavlink's own tlog reader returns them."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    counts: Counter = Counter()
    try:
        while (msg := conn.recv_msg()) is not None:
            counts[msg.get_type()] += 1
    finally:
        conn.close()
    return counts


class DataflashError(Exception):
    """pymavlink's DataFlash reader could not read the file (one line)."""


@dataclass(frozen=True, slots=True)
class DataflashContents:
    """What :func:`read_dataflash` found: ``counts`` by message name, the time span (UNIX s,
    DFReader's clock: GPS time where the log has it) and the first firmware MSG, if any."""

    counts: MappingProxyType
    t_first_unix_s: float
    t_last_unix_s: float
    firmware: str


@contextlib.contextmanager
def _silenced() -> Iterator[None]:
    """File descriptors 1 and 2 to /dev/null for the block: DFReader's C indexer prints a
    "bad header" line per byte of a corrupt stretch straight to the process's stderr."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def read_dataflash(path: str | Path) -> DataflashContents:
    """Index a DataFlash ``.bin`` with pymavlink's ``DFReader_binary`` (no message decoded
    except the first and the last, and the firmware MSG)."""
    from pymavlink import DFReader

    try:
        with _silenced():
            r = DFReader.DFReader_binary(str(path), zero_time_base=False)
            try:
                counts = {
                    r.id_to_name[i]: int(c)
                    for i, c in enumerate(r.counts)
                    if c and i in r.id_to_name
                }
                first = r.recv_msg()
                t_first = float(first._timestamp) if first is not None else float("nan")
                t_last = float(r.last_timestamp())
                r.rewind()
                msg = r.recv_match(type="MSG")
                firmware = str(getattr(msg, "Message", "")) if msg is not None else ""
            finally:
                r.close()
    except Exception as exc:  # a third-party parser on arbitrary bytes: any failure is "unreadable"
        raise DataflashError(f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
    return DataflashContents(MappingProxyType(counts), t_first, t_last, firmware)
