"""What a log holds, and what the coopnav filter can do with it.

:func:`summarize` reads any log :func:`tools.logread.detect_format` recognises and returns
a :class:`LogSummary`: the messages by type with their count and mean rate (count over the
log's span: the data's own time, HIL_SENSOR's ``time_usec``, when the log holds it -- a
lockstep log's records span a fraction of its flight -- else the records' stamps), the span
in UTC, bad/corrupt chunks and a torn tail, the MAVLink versions,
the systems and components seen (with what their HEARTBEAT says they are), and -- the
point of it -- what the companion needs that is missing and what can still be done:

==============  ===================================  ===========================================
need            the filter reads                     seen instead in other systems' logs
==============  ===================================  ===========================================
IMU             HIL_SENSOR                           RAW_IMU, SCALED_IMU*, HIGHRES_IMU (DataFlash: IMU*)
raw GNSS        COOPNAV_GNSS_EPOCH + COOPNAV_GNSS_OBS GPS_RAW_INT, GPS2_RAW, GPS_INPUT: a fix only
UWB ranges      RANGING_BEACON                       (DataFlash: BCN)
UGV state       GLOBAL_POSITION_INT from system 2    GLOBAL_POSITION_INT of another system
truth           COOPNAV_TRUTH (errors; optional)     --
==============  ===================================  ===========================================

A DataFlash ``.bin`` is indexed with pymavlink's DFReader (through
:mod:`coopnav_mav.link.logformats`): types, counts, rates, span, firmware.

:meth:`LogSummary.to_json` is the JSON form; :func:`render` a rich renderable and
:func:`render_text` the same as plain text.
"""

from __future__ import annotations

import io
import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from coopnav_mav.link.framing import HEADER_LEN_V1, HEADER_LEN_V2, MAGIC_V2
from coopnav_mav.link.logformats import (
    DataflashError,
    heartbeat_kind,
    message_table,
    read_dataflash,
)

from .logread import DATAFLASH, FORMAT_NAMES, TLOG, LogError, TlogReader, detect_format

UGV_SYSID = 2
"""The UGV's MAVLink system id (the codec's default vehicle map: 1 UAV, 2 UGV)."""
HEARTBEAT_ID = 0
HIL_SENSOR_ID = 107
"""HIL_SENSOR: its ``time_usec`` (the payload's first field, a uint64) is the data's own
clock, which a lockstep or sped-up simulation runs faster than the wall clock the tlog
stamps its records with."""
UNIX_US_MIN = 10**15  # a time_usec below this (2001) is a boot clock, not UNIX time
CLOCKS_AGREE = 0.05  # data and wall spans within 5 %: a real-time log


@dataclass(frozen=True, slots=True)
class MessageCount:
    """One message type: count, mean rate over the log's span, the systems that sent it."""

    name: str
    count: int
    rate_hz: float
    systems: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class SystemSeen:
    """A (system, component) that sent frames; ``kind`` from its HEARTBEAT, if any."""

    sysid: int
    compid: int
    messages: int
    kind: str = ""


@dataclass(frozen=True, slots=True)
class Need:
    """One input the companion needs: ``present`` or not, and what the log holds instead."""

    what: str
    wants: str
    present: bool
    detail: str


@dataclass(frozen=True, slots=True)
class _NeedSpec:
    what: str
    wants: tuple[str, ...]  # all of these, for ``present``
    instead: tuple[str, ...] = ()  # what other systems log for the same thing
    instead_note: str = ""
    system: int | None = None  # the wanted messages must come from this system
    optional: bool = False


NEEDS = (
    _NeedSpec(
        "IMU",
        ("HIL_SENSOR",),
        ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU", "IMU", "IMU2",
         "IMU3"),
        "instead (not read by the filter)",
    ),
    _NeedSpec(
        "raw GNSS",
        ("COOPNAV_GNSS_EPOCH", "COOPNAV_GNSS_OBS"),
        ("GPS_RAW_INT", "GPS2_RAW", "GPS_INPUT", "GPS", "GPS2"),
        "instead: a receiver's fix only, no pseudoranges",
    ),
    _NeedSpec("UWB ranges", ("RANGING_BEACON",), ("BCN",), "instead (not read by the filter)"),
    _NeedSpec("UGV state", ("GLOBAL_POSITION_INT",), system=UGV_SYSID),
    _NeedSpec("truth", ("COOPNAV_TRUTH",), optional=True),
)  # fmt: skip


@dataclass(frozen=True, slots=True)
class LogSummary:
    """What one log holds (module docstring).  Times are UNIX seconds (NaN: no message);
    ``companion_ready``: the companion can run on it (IMU and raw GNSS are there)."""

    path: str
    format: str
    size_bytes: int
    messages: tuple[MessageCount, ...]
    t_first_unix_s: float
    t_last_unix_s: float
    needs: tuple[Need, ...]
    can_do: tuple[str, ...]
    companion_ready: bool
    bad_chunks: int = 0
    bad_bytes: int = 0
    torn_tail_bytes: int = 0
    unknown_id: int = 0
    bad_crc_ids: tuple[tuple[str, int], ...] = ()
    mavlink_versions: tuple[tuple[str, int], ...] = ()  # ("1" | "2" | "2 signed", frames)
    systems: tuple[SystemSeen, ...] = ()
    time_backwards: int = 0
    firmware: str = ""
    # the data's own clock (HIL_SENSOR time_usec), s; NaN when the log has none
    data_t_first_s: float = math.nan
    data_t_last_s: float = math.nan

    @property
    def format_name(self) -> str:
        return FORMAT_NAMES[self.format]

    @property
    def n_messages(self) -> int:
        return sum(m.count for m in self.messages)

    @property
    def duration_s(self) -> float:
        """The span of the tlog's own record stamps (the wall clock of the recorder)."""
        return self.t_last_unix_s - self.t_first_unix_s

    @property
    def data_duration_s(self) -> float:
        """The span of the data's own clock (HIL_SENSOR); NaN without one."""
        return self.data_t_last_s - self.data_t_first_s

    @property
    def faster_than_real_time(self) -> bool:
        """The data's clock ran faster than the recorder's (a lockstep or sped-up run)."""
        d, w = self.data_duration_s, self.duration_s
        return math.isfinite(d) and w > 0 and d > w * (1.0 + CLOCKS_AGREE)

    @property
    def _data_is_unix(self) -> bool:
        return math.isfinite(self.data_t_first_s) and self.data_t_first_s * 1e6 >= UNIX_US_MIN

    def count(self, name: str) -> int:
        return next((m.count for m in self.messages if m.name == name), 0)

    def to_json(self) -> dict:
        return {
            "path": self.path,
            "format": self.format,
            "format_name": self.format_name,
            "size_bytes": self.size_bytes,
            "messages_total": self.n_messages,
            "messages": {
                m.name: {"count": m.count, "rate_hz": _num(m.rate_hz), "systems": list(m.systems)}
                for m in self.messages
            },
            "t_first_utc": _utc(self.t_first_unix_s),
            "t_last_utc": _utc(self.t_last_unix_s),
            "duration_s": _num(self.duration_s),
            "data_t_first_utc": _utc(self.data_t_first_s) if self._data_is_unix else None,
            "data_t_last_utc": _utc(self.data_t_last_s) if self._data_is_unix else None,
            "data_duration_s": _num(self.data_duration_s),
            "rates_over": "data" if math.isfinite(self.data_duration_s) else "records",
            "bad_chunks": self.bad_chunks,
            "bad_bytes": self.bad_bytes,
            "bad_crc_ids": dict(self.bad_crc_ids),
            "torn_tail_bytes": self.torn_tail_bytes,
            "unknown_id": self.unknown_id,
            "time_backwards": self.time_backwards,
            "mavlink_versions": dict(self.mavlink_versions),
            "systems": [
                {"sysid": s.sysid, "compid": s.compid, "messages": s.messages, "kind": s.kind}
                for s in self.systems
            ],
            "firmware": self.firmware,
            "needs": [
                {"what": n.what, "wants": n.wants, "present": n.present, "detail": n.detail}
                for n in self.needs
            ],
            "can_do": list(self.can_do),
            "companion_ready": self.companion_ready,
        }


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _utc(t_unix_s: float) -> str | None:
    if not math.isfinite(t_unix_s):
        return None
    return datetime.fromtimestamp(t_unix_s, tz=UTC).isoformat(timespec="milliseconds")


def _utc_text(t_unix_s: float) -> str:
    return datetime.fromtimestamp(t_unix_s, tz=UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"


# ------------------------------------------------------------------------------ reading


def summarize(path: str | Path) -> LogSummary:
    """The :class:`LogSummary` of a tlog or DataFlash log (:class:`LogError` if the file is
    none, one line)."""
    fmt = detect_format(path)
    if fmt == DATAFLASH:
        return _summarize_dataflash(Path(path))
    return _summarize_tlog(Path(path))


def _summarize_tlog(path: Path) -> LogSummary:
    table = message_table()
    reader = TlogReader(path, table)
    counts: Counter = Counter()  # (msgid, sysid, compid) -> n
    first: dict[int, float] = {}
    last: dict[int, float] = {}
    kinds: dict[tuple[int, int], str] = {}
    backwards = 0
    t_prev = -math.inf
    data_first, data_last = math.inf, -math.inf
    for t, fr in reader:
        if fr[0] == MAGIC_V2:
            msgid, sysid, compid, hlen = fr[7] | (fr[8] << 8) | (fr[9] << 16), fr[5], fr[6], 10
        else:
            msgid, sysid, compid, hlen = fr[5], fr[3], fr[4], 6
        counts[msgid, sysid, compid] += 1
        if msgid == HIL_SENSOR_ID:  # MAVLink 2 trims trailing zeros: pad back to 8 bytes
            us = int.from_bytes(bytes(fr[hlen : hlen + min(8, fr[1])]).ljust(8, b"\0"), "little")
            data_first, data_last = min(data_first, us * 1e-6), max(data_last, us * 1e-6)
        if msgid not in first:
            first[msgid] = t
        last[msgid] = t
        if t < t_prev:
            backwards += 1
        t_prev = t
        if msgid == HEARTBEAT_ID and (sysid, compid) not in kinds:
            kinds[sysid, compid] = heartbeat_kind(fr[hlen : hlen + fr[1]])
    st = reader.stats
    if st.records == 0:
        raise LogError(f"{path}: a tlog without one whole record")
    assert HEADER_LEN_V1 == 6 and HEADER_LEN_V2 == 10  # the offsets used above
    t0, t1 = min(first.values()), max(last.values())
    span = t1 - t0
    if not math.isfinite(data_first):
        data_first = data_last = math.nan
    elif data_last > data_first:  # rates over the data's own time
        span = data_last - data_first
    by_id: Counter = Counter()
    systems_of: dict[int, set[int]] = {}
    per_sys: Counter = Counter()
    for (msgid, sysid, compid), n in counts.items():
        by_id[msgid] += n
        systems_of.setdefault(msgid, set()).add(sysid)
        per_sys[sysid, compid] += n
    messages = tuple(
        MessageCount(_name(table, k), n, n / span if span > 0 else math.nan,
                     tuple(sorted(systems_of[k])))
        for k, n in sorted(by_id.items(), key=lambda kv: (-kv[1], _name(table, kv[0])))
    )  # fmt: skip
    systems = tuple(
        SystemSeen(s, c, n, kinds.get((s, c), "")) for (s, c), n in sorted(per_sys.items())
    )
    versions = {"1": st.v1, "2": st.v2 - st.signed, "2 signed": st.signed}
    needs, can_do, ready = assess(messages, TLOG)
    return LogSummary(
        path=str(path),
        format=TLOG,
        size_bytes=st.size_bytes,
        messages=messages,
        t_first_unix_s=t0,
        t_last_unix_s=t1,
        needs=needs,
        can_do=can_do,
        companion_ready=ready,
        bad_chunks=st.bad_chunks,
        bad_bytes=st.bad_bytes,
        torn_tail_bytes=st.torn_tail_bytes,
        unknown_id=st.unknown_id,
        bad_crc_ids=tuple((_name(table, k), n) for k, n in st.bad_crc_ids.most_common()),
        mavlink_versions=tuple((k, v) for k, v in versions.items() if v),
        systems=systems,
        time_backwards=backwards,
        data_t_first_s=data_first,
        data_t_last_s=data_last,
    )


def _name(table, msgid: int) -> str:
    d = table.get(msgid)
    return d.name if d is not None else f"id {msgid}"


def _summarize_dataflash(path: Path) -> LogSummary:
    try:
        df = read_dataflash(path)
    except DataflashError as exc:
        raise LogError(
            f"{path}: an ArduPilot DataFlash log pymavlink cannot read ({exc})"[:300]
        ) from None
    counts = {k: v for k, v in df.counts.items() if k != "FMT"}
    if not counts:
        raise LogError(f"{path}: an ArduPilot DataFlash log without data messages")
    span = df.t_last_unix_s - df.t_first_unix_s
    messages = tuple(
        MessageCount(k, n, n / span if span > 0 else math.nan)
        for k, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    )
    needs, can_do, ready = assess(messages, DATAFLASH)
    return LogSummary(
        path=str(path),
        format=DATAFLASH,
        size_bytes=path.stat().st_size,
        messages=messages,
        t_first_unix_s=df.t_first_unix_s,
        t_last_unix_s=df.t_last_unix_s,
        needs=needs,
        can_do=can_do,
        companion_ready=ready,
        firmware=df.firmware,
    )


# ------------------------------------------------------------------------------ judging


def assess(
    messages: tuple[MessageCount, ...], fmt: str
) -> tuple[tuple[Need, ...], tuple[str, ...], bool]:
    """(needs, what can be done, companion ready) from the messages a log holds."""
    by_name = {m.name: m for m in messages}
    needs = tuple(_need(spec, by_name) for spec in NEEDS)
    have = {n.what: n.present for n in needs}
    instead = {s.what: [x for x in s.instead if x in by_name] for s in NEEDS}
    ready = have["IMU"] and have["raw GNSS"]
    can: list[str] = []
    if fmt == DATAFLASH:
        can.append(
            "an ArduPilot onboard (DataFlash) log, not a telemetry log: the replay runs on "
            "tlogs of the companion's MAVLink traffic"
        )
    if ready:
        can.append("the companion can run on it: the GNSS/INS filter from HIL_SENSOR and raw GNSS")
        can.append(
            "UWB ranges: the cooperative part runs"
            if have["UWB ranges"]
            else "no UWB: no cooperative part (GNSS/INS only; the planner has nothing to improve)"
        )
        if not have["UGV state"]:
            can.append(
                "no UGV state (GLOBAL_POSITION_INT from system 2): the planner cannot be replayed"
            )
        can.append(
            "truth (COOPNAV_TRUTH): the report shows errors against it"
            if have["truth"]
            else "no truth: the report shows no position errors (they need COOPNAV_TRUTH)"
        )
    else:
        fixes, imus = instead["raw GNSS"], instead["IMU"]
        if fixes and (imus or have["IMU"]):
            imu = "/".join(imus) if imus else "HIL_SENSOR"
            can.append(
                f"{'/'.join(fixes)} + {imu}: a loosely coupled replay would be possible; not built"
            )
        elif fixes:
            can.append(f"{'/'.join(fixes)} only: a position track, no filter; not built")
        elif have["IMU"] or imus:
            can.append("IMU only, no GNSS: inertial dead reckoning only; not built")
        else:
            can.append("none of the filter's inputs: nothing to replay")
        if not have["UWB ranges"]:
            can.append("no UWB: no cooperative part")
    return needs, tuple(can), ready


def _need(spec: _NeedSpec, by_name: Mapping[str, MessageCount]) -> Need:
    held = [by_name[w] for w in spec.wants if w in by_name]
    from_system = all(spec.system is None or spec.system in m.systems for m in held)
    present = len(held) == len(spec.wants) and from_system
    wants = " + ".join(spec.wants) + (f" from system {spec.system}" if spec.system else "")
    listed = ", ".join(f"{m.name} {m.count:,}" for m in held)
    if present:
        return Need(spec.what, wants, True, listed)
    parts = []
    if held and not from_system:
        parts.append(f"{listed} only from system {_ids(held[0].systems)}")
    elif held:
        parts.append(f"only {listed}")
    alt = [by_name[x] for x in spec.instead if x in by_name]
    if alt:
        parts.append(", ".join(f"{m.name} {m.count:,}" for m in alt) + f" {spec.instead_note}")
    detail = "missing" + (" (optional)" if spec.optional else "")
    return Need(spec.what, wants, False, detail + (": " + "; ".join(parts) if parts else ""))


def _ids(systems: tuple[int, ...]) -> str:
    return ", ".join(str(s) for s in systems)


# ---------------------------------------------------------------------------- rendering


def render(s: LogSummary):
    """A rich renderable of the summary (header, needs, messages, systems)."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    head = Text()
    head.append(f"{s.path}\n", style="bold")
    head.append(f"{s.format_name}, {s.size_bytes:,} bytes")
    if s.firmware:
        head.append(f", {s.firmware}")
    head.append("\n")
    if s.faster_than_real_time:
        when = (
            f"{_utc_text(s.data_t_first_s)} to {_utc_text(s.data_t_last_s)} "
            if s._data_is_unix
            else ""
        )
        head.append(
            f"data time {when}({s.data_duration_s:.1f} s of flight, by HIL_SENSOR), recorded "
            f"in {s.duration_s:.1f} s of wall time (a lockstep or sped-up run: rates are per "
            f"second of data time); {s.n_messages:,} messages of {len(s.messages)} types\n"
        )
    elif math.isfinite(s.t_first_unix_s):
        head.append(
            f"{_utc_text(s.t_first_unix_s)} to {_utc_text(s.t_last_unix_s)} ({s.duration_s:.1f} s), "
            f"{s.n_messages:,} messages of {len(s.messages)} types\n"
        )
    if s.format == TLOG:
        versions = ", ".join(f"MAVLink {k}: {v:,}" for k, v in s.mavlink_versions)
        head.append(f"{versions}\n")
        bad = f"bad chunks: {s.bad_chunks:,} ({s.bad_bytes:,} bytes)"
        if s.bad_crc_ids:
            ids = ", ".join(f"{name} x{n}" for name, n in s.bad_crc_ids[:3])
            bad += f"; they start at well-formed frames with a failed CRC: {ids}"
        head.append(bad + "\n", style="yellow" if s.bad_chunks else "")
        if s.torn_tail_bytes:
            head.append(
                f"torn last record: {s.torn_tail_bytes} bytes after the last whole frame "
                "(the log was cut while writing)\n",
                style="yellow",
            )
        if s.unknown_id:
            head.append(f"frames of unknown ids (CRC unchecked): {s.unknown_id:,}\n")
        if s.time_backwards:
            head.append(f"timestamps going backwards: {s.time_backwards:,}\n", style="yellow")
    verdict = Text(
        "the companion can run on this log\n" if s.companion_ready
        else "the companion cannot run on this log\n",
        style="bold green" if s.companion_ready else "bold red",
    )  # fmt: skip
    for line in s.can_do:
        verdict.append(f"  - {line}\n")

    needs = Table(title="What the filter needs", title_justify="left", expand=False)
    for col in ("need", "reads", "in this log"):
        needs.add_column(col)
    for n in s.needs:
        needs.add_row(n.what, n.wants, Text(n.detail, style="green" if n.present else "red"))

    msgs = Table(title="Messages", title_justify="left")
    msgs.add_column("type")
    msgs.add_column("count", justify="right")
    msgs.add_column("rate Hz", justify="right")
    if s.format == TLOG:
        msgs.add_column("systems")
    for m in s.messages:
        row = [m.name, f"{m.count:,}", f"{m.rate_hz:.2f}" if math.isfinite(m.rate_hz) else "-"]
        if s.format == TLOG:
            row.append(_ids(m.systems))
        msgs.add_row(*row)
    parts = [head, verdict, needs]
    if s.systems:
        sys_t = Table(title="Systems", title_justify="left")
        for col in ("system", "component", "messages", "heartbeat says"):
            sys_t.add_column(col, justify="right" if col == "messages" else "left")
        for x in s.systems:
            sys_t.add_row(str(x.sysid), str(x.compid), f"{x.messages:,}", x.kind or "-")
        parts.append(sys_t)
    parts.append(msgs)
    return Group(*parts)


def render_text(s: LogSummary, width: int = 100) -> str:
    """:func:`render` as plain text (no colour, no control codes)."""
    from rich.console import Console

    buf = io.StringIO()
    Console(file=buf, width=width, color_system=None, highlight=False).print(render(s))
    return buf.getvalue()
