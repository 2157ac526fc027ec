"""RINEX observation files (2.10/2.11 and 3.0x) -> :class:`RinexObs`, a struct of arrays per epoch.

Parsing is by fixed columns, as the format defines them, because real files glue fields
and leave blanks that whitespace splitting gets wrong:

* an observation is ``F14.3`` + LLI (``I1``) + signal strength (``I1``): 16 characters.
  RINEX 2 writes five per line and continues on the next line for more types; RINEX 3 writes
  one line per satellite (``A1,I2.2`` id, then all of its system's types);
* RINEX 2 epoch lines hold up to 12 satellite ids (``A1,I2`` from column 33) and continue
  on further lines for more; the optional receiver clock offset is ``F12.9`` at column 69
  (RINEX 3: ``F15.12`` at column 42 of the ``>`` line).

Blank fields and the value ``0.000`` are "no observation" (RINEX 2.11 section 5.1 and
RINEX 3 say missing observations are written as blanks or zero) and become NaN; blank LLI
and signal-strength digits become 0.

Epoch flags: 0 (ok) and 1 (power failure since the previous epoch) carry observations and
become :class:`ObsEpoch`; 2-5 (antenna moving, new site, header information, external
event) are followed by ``n`` special records (header lines), which are skipped and counted
in ``RinexObs.events`` -- except that a new ``# / TYPES OF OBSERV`` / ``SYS / # / OBS
TYPES`` among them takes effect for the following epochs; 6 (cycle-slip records, same
layout as observations) become :class:`CycleSlipRecord` in ``RinexObs.slips``.

Satellites of GPS, GLONASS, Galileo and BeiDou keep their RINEX ids (``G05``, ``R03``,
``E11``, ``C21``; a blank system letter in RINEX 2 is GPS); rows of other systems (SBAS
``S``, QZSS ``J``, NavIC ``I``) are skipped and counted in ``RinexObs.skipped``.

Every epoch's arrays use the same columns, ``RinexObs.obs_types``: the union of the
header's types over all systems (RINEX 3 lists them per system), in order of first
appearance.  A satellite's values are NaN in the columns its system does not observe.

Time tags are the receiver's (its clock error is in the observables), read in the file's
time system (``TIME OF FIRST OBS``; GPS by default, GLONASS-only RINEX 2 files GLO) and
converted to continuous GPS seconds: GPS/GAL/QZS as they are, GLO/UTC plus leap seconds
(the header's ``LEAP SECONDS`` when given, else the table of :mod:`.gnss_time`), BDT plus
14 s.

Values are converted to numbers in one vectorised pass over the whole file (numpy parses
the fixed-width byte fields); a malformed field is then located by a scan of the offending
rows, so that the ``ValueError`` names its line.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from coopnav_mav.core.enums import SYSTEMS
from coopnav_mav.core.gnss_time import BDT_MINUS_GPS_S, GPS_EPOCH, leap_seconds_at_utc

FIELD_WIDTH = 16
"""Characters per observation: F14.3 value, LLI digit, signal-strength digit."""
_V2_PER_LINE = 5
_V2_SATS_PER_LINE = 12
_V2_TYPES_PER_LINE = 9
_KNOWN_SYSTEMS = frozenset(SYSTEMS)
_EVENT_FLAGS = frozenset((2, 3, 4, 5))
_GPS_LIKE_SCALES = ("GPS", "GAL", "QZS", "IRN")


@dataclass(frozen=True, slots=True)
class ObsHeader:
    """The header records a positioning program needs (RINEX labels in the comments)."""

    version: float  # RINEX VERSION / TYPE
    system: str  # file's system letter: G, R, E, C, M (mixed), ...
    marker_name: str  # MARKER NAME
    receiver_type: str  # REC # / TYPE / VERS
    antenna_type: str  # ANT # / TYPE
    approx_pos_ecef_m: tuple[float, float, float] | None  # APPROX POSITION XYZ (None if 0/absent)
    antenna_delta_hen_m: tuple[float, float, float]  # ANTENNA: DELTA H/E/N
    obs_types: Mapping[str, tuple[str, ...]]  # per system letter (RINEX 2: the same for all)
    interval_s: float  # INTERVAL (NaN if absent)
    time_of_first_obs_gps_s: float  # TIME OF FIRST OBS (NaN if absent)
    time_system: str  # its time system: GPS, GLO, GAL, BDT, ...
    leap_seconds: int | None  # LEAP SECONDS, if present
    glonass_channels: Mapping[str, int] = field(default_factory=dict)  # GLONASS SLOT / FRQ #


@dataclass(frozen=True, slots=True, eq=False)
class ObsEpoch:
    """One epoch's observations (struct of arrays: one row a satellite, one column a type).

    ``values`` are as printed in the file (metres for code, cycles for phase, Hz for
    Doppler, the receiver's unit -- usually dB-Hz -- for signal strength), NaN where blank
    or zero; ``lli``/``ssi`` are the loss-of-lock indicator and signal-strength digits
    (0 where blank).  LLI bit 0 = lost lock (possible cycle slip) since the previous
    observation, bit 1 = half-cycle ambiguity / opposite wavelength factor, bit 2 =
    anti-spoofing (RINEX 2) or half-cycle ambiguity possible (RINEX 3)."""

    t_gps_s: float  # the receiver's time tag of the epoch, in GPS seconds
    flag: int  # 0 ok, 1 power failure between the previous epoch and this one
    sat_ids: tuple[str, ...]
    obs_types: tuple[str, ...]
    values: np.ndarray  # (N, T) float
    lli: np.ndarray  # (N, T) int8
    ssi: np.ndarray  # (N, T) int8
    rx_clock_offset_s: float = math.nan  # receiver clock offset on the epoch line, if any
    line_no: int = 0  # line of the epoch record in the file (1-based)

    @property
    def n(self) -> int:
        return len(self.sat_ids)

    def column(self, obs_type: str) -> np.ndarray:
        """Values of one type (N,), NaN for every row when the file has no such type."""
        try:
            return self.values[:, self.obs_types.index(obs_type)]
        except ValueError:
            return np.full(self.n, np.nan)


@dataclass(frozen=True, slots=True)
class CycleSlipRecord:
    """An epoch-flag-6 record: the receiver reports cycle slips of these satellites."""

    t_gps_s: float
    sat_ids: tuple[str, ...]
    line_no: int


@dataclass(frozen=True, slots=True, eq=False)
class RinexObs:
    """A parsed observation file: header, epochs in file order, and what was set aside."""

    header: ObsHeader
    epochs: tuple[ObsEpoch, ...]
    obs_types: tuple[str, ...]  # the columns of every epoch's arrays
    slips: tuple[CycleSlipRecord, ...] = ()
    events: Mapping[int, int] = field(default_factory=dict)  # event flag -> count (2-5)
    skipped: Mapping[str, int] = field(default_factory=dict)  # system letter -> rows skipped

    def __repr__(self) -> str:
        return (
            f"RinexObs(version={self.header.version}, marker={self.header.marker_name!r}, "
            f"epochs={len(self.epochs)}, obs_types={self.obs_types}, skipped={dict(self.skipped)})"
        )


# ----------------------------------------------------------------------------- header


def _label(line: str) -> str:
    return line[60:80].strip()


def _float(s: str, where: str, what: str) -> float:
    s = s.strip()
    if not s:
        return math.nan
    try:
        return float(s.replace("D", "E").replace("d", "e"))
    except ValueError as exc:
        raise ValueError(f"{where}: bad {what} {s!r}") from exc


def _int(s: str, where: str, what: str) -> int:
    s = s.strip()
    try:
        return int(s)
    except ValueError as exc:
        raise ValueError(f"{where}: bad {what} {s!r}") from exc


def _triple(line: str, where: str, what: str) -> tuple[float, float, float]:
    x, y, z = (_float(line[c : c + 14], where, what) for c in (0, 14, 28))
    return (x, y, z)


class _Types:
    """Observation types as the header (and later event records) declare them."""

    def __init__(self, version: float) -> None:
        self.v3 = version >= 3
        self.by_sys: dict[str, list[str]] = {}
        self.announced: dict[str, int] = {}
        self._current: str | None = None  # the system a continuation line belongs to

    def add_line(self, line: str, where: str) -> None:
        """One ``# / TYPES OF OBSERV`` (RINEX 2: system ``*``) or ``SYS / # / OBS TYPES``
        line: a count starts a new list, a blank count continues the current one."""
        if self.v3:
            sysl, count, first, per_line, width = line[0:1].strip(), line[3:6], 7, 13, 4
        else:
            sysl, count, first, per_line, width = "*", line[:6], 6, _V2_TYPES_PER_LINE, 6
        if count.strip() and (sysl or not self.v3):
            self.announced[sysl] = _int(count, where, "number of observation types")
            self.by_sys[sysl] = []
            self._current = sysl
        elif self._current is None:
            raise ValueError(f"{where}: observation-type continuation line without a count")
        types = self.by_sys[self._current]
        for k in range(per_line):
            tok = line[first + width * k : first + width * (k + 1)].strip()
            if tok:
                types.append(tok)

    def check(self, where: str) -> None:
        for sysl, want in self.announced.items():
            if len(self.by_sys[sysl]) != want:
                who = "the file" if sysl == "*" else f"system {sysl}"
                raise ValueError(
                    f"{where}: {want} observation types announced for {who}, "
                    f"{len(self.by_sys[sysl])} listed"
                )

    def for_system(self, sysl: str) -> tuple[str, ...] | None:
        types = self.by_sys.get("*") if not self.v3 else self.by_sys.get(sysl)
        return tuple(types) if types is not None else None


def _calendar_gps_s(
    y: int, mo: int, d: int, h: int, mi: int, sec: float, scale: str, leap: int | None
) -> float:
    """Continuous GPS seconds of a calendar instant read in the time scale ``scale``."""
    base = _dt.datetime(y, mo, d, h, mi, tzinfo=_dt.UTC)
    t = (base - GPS_EPOCH).total_seconds() + sec
    if scale in _GPS_LIKE_SCALES:
        return t
    if scale in ("GLO", "UTC"):
        return t + (leap if leap is not None else leap_seconds_at_utc(base))
    if scale == "BDT":
        return t - BDT_MINUS_GPS_S
    raise ValueError(f"unknown time system {scale!r}")


def _parse_header(lines: list[str]) -> tuple[ObsHeader, _Types, int]:
    if not lines or _label(lines[0]) != "RINEX VERSION / TYPE":
        if lines and "COMPACT RINEX" in lines[0]:
            raise ValueError(
                "line 1: Hatanaka-compressed (CRINEX) file; decompress it first (crx2rnx)"
            )
        raise ValueError("line 1: not a RINEX file (no 'RINEX VERSION / TYPE')")
    first = lines[0]
    version = _float(first[:9], "line 1", "RINEX version")
    if not (2.0 <= version < 5.0):
        raise ValueError(f"line 1: RINEX version {version} is not supported (2.x or 3.x)")
    if first[20:21].upper() != "O":
        raise ValueError(f"line 1: file type {first[20:21]!r} is not observation data ('O')")
    system = first[40:41].upper().strip() or "G"
    types = _Types(version)
    hdr: dict = {
        "marker_name": "",
        "receiver_type": "",
        "antenna_type": "",
        "approx_pos_ecef_m": None,
        "antenna_delta_hen_m": (0.0, 0.0, 0.0),
        "interval_s": math.nan,
        "leap_seconds": None,
    }
    first_obs: tuple | None = None
    time_system = ""
    glo: dict[str, int] = {}
    for k, line in enumerate(lines[1:], start=2):
        where = f"line {k}"
        lab = _label(line)
        if lab == "END OF HEADER":
            types.check(where)
            scale = time_system or ("GLO" if system == "R" else "GPS")
            t_first = math.nan
            if first_obs is not None:
                try:
                    t_first = _calendar_gps_s(*first_obs, scale, hdr["leap_seconds"])
                except ValueError as exc:
                    raise ValueError(f"TIME OF FIRST OBS: {exc}") from exc
            if not types.by_sys:
                raise ValueError(f"{where}: the header declares no observation types")
            by_sys = (
                {s: tuple(types.by_sys["*"]) for s in SYSTEMS}
                if not types.v3
                else {s: tuple(t) for s, t in types.by_sys.items()}
            )
            header = ObsHeader(
                version=version,
                system=system,
                obs_types=MappingProxyType(by_sys),
                time_of_first_obs_gps_s=t_first,
                time_system=scale,
                glonass_channels=MappingProxyType(glo),
                **hdr,
            )
            return header, types, k
        if lab == "MARKER NAME":
            hdr["marker_name"] = line[:60].strip()
        elif lab == "REC # / TYPE / VERS":
            hdr["receiver_type"] = line[20:40].strip()
        elif lab == "ANT # / TYPE":
            hdr["antenna_type"] = line[20:40].strip()
        elif lab == "APPROX POSITION XYZ":
            xyz = _triple(line, where, "APPROX POSITION XYZ")
            ok = all(math.isfinite(v) for v in xyz) and any(v != 0.0 for v in xyz)
            hdr["approx_pos_ecef_m"] = xyz if ok else None
        elif lab == "ANTENNA: DELTA H/E/N":
            hen = _triple(line, where, "ANTENNA: DELTA H/E/N")
            hdr["antenna_delta_hen_m"] = tuple(0.0 if math.isnan(v) else v for v in hen)
        elif lab in ("# / TYPES OF OBSERV", "SYS / # / OBS TYPES"):
            types.add_line(line, where)
        elif lab == "INTERVAL":
            hdr["interval_s"] = _float(line[:10], where, "INTERVAL")
        elif lab == "TIME OF FIRST OBS":
            try:
                first_obs = (
                    int(line[0:6]),
                    int(line[6:12]),
                    int(line[12:18]),
                    int(line[18:24]),
                    int(line[24:30]),
                    float(line[30:43]),
                )
            except ValueError as exc:
                raise ValueError(f"{where}: bad TIME OF FIRST OBS {line[:43].strip()!r}") from exc
            time_system = line[48:51].strip().upper()
        elif lab == "LEAP SECONDS":
            hdr["leap_seconds"] = _int(line[:6], where, "LEAP SECONDS")
        elif lab == "GLONASS SLOT / FRQ #":
            for j in range(8):
                sat = line[4 + 7 * j : 7 + 7 * j].strip()
                if sat:
                    glo[f"R{_int(sat[1:], where, 'GLONASS slot'):02d}"] = _int(
                        line[8 + 7 * j : 10 + 7 * j], where, "GLONASS frequency number"
                    )
    raise ValueError("the header has no END OF HEADER line")


# ----------------------------------------------------------------------------- body


@dataclass(slots=True)
class _Rows:
    """Raw satellite records gathered during the scan, converted in one pass at the end."""

    layouts: list[tuple[str, ...]] = field(default_factory=list)
    layout_index: dict[tuple[str, ...], int] = field(default_factory=dict)
    text: list[list[str]] = field(default_factory=list)  # per layout: fixed-width strings
    line_no: list[list[int]] = field(default_factory=list)  # per layout: first line of the row
    row_of: list[list[int]] = field(default_factory=list)  # per layout: global row number
    n_rows: int = 0
    v3: bool = False

    def layout(self, types: tuple[str, ...]) -> int:
        i = self.layout_index.get(types)
        if i is None:
            i = len(self.layouts)
            self.layout_index[types] = i
            self.layouts.append(types)
            self.text.append([])
            self.line_no.append([])
            self.row_of.append([])
        return i

    def add(self, layout: int, text: str, line_no: int) -> int:
        self.text[layout].append(text)
        self.line_no[layout].append(line_no)
        self.row_of[layout].append(self.n_rows)
        self.n_rows += 1
        return self.n_rows - 1


@dataclass(slots=True)
class _PendingEpoch:
    t_gps_s: float
    flag: int
    sat_ids: list[str]
    rows: list[int]
    clock_s: float
    line_no: int


def _sat_id(tok: str, where: str) -> str:
    """RINEX id from a 3-character field (``G05``, ``G 5``, `` 5`` = GPS)."""
    sysl = tok[0:1].strip().upper() or "G"
    num = tok[1:3].strip()
    if not num.isdigit():
        raise ValueError(f"{where}: bad satellite id {tok!r}")
    return f"{sysl}{int(num):02d}"


class _Parser:
    def __init__(self, lines: list[str], header: ObsHeader, types: _Types, body: int) -> None:
        self.lines = lines
        self.header = header
        self.types = types
        self.k = body
        self.rows = _Rows(v3=types.v3)
        self.epochs: list[_PendingEpoch] = []
        self.slips: list[CycleSlipRecord] = []
        self.events: dict[int, int] = {}
        self.skipped: dict[str, int] = {}
        self.scale = header.time_system
        self.leap = header.leap_seconds

    # helpers ---------------------------------------------------------------
    def _line(self, k: int, what: str) -> str:
        if k >= len(self.lines):
            raise ValueError(f"line {k + 1}: file ends inside an epoch record (expected {what})")
        return self.lines[k]

    def _time(self, fields: tuple[str, ...], where: str, four_digit: bool) -> float:
        try:
            y, mo, d, h, mi = (int(f) for f in fields[:5])
            sec = float(fields[5])
        except ValueError as exc:
            raise ValueError(f"{where}: bad epoch time {' '.join(fields)!r}") from exc
        if not four_digit:
            y += 2000 if y < 80 else 1900
        try:
            return _calendar_gps_s(y, mo, d, h, mi, sec, self.scale, self.leap)
        except ValueError as exc:
            raise ValueError(f"{where}: bad epoch time {' '.join(fields)!r} ({exc})") from exc

    def _special_records(self, start: int, n: int) -> None:
        """Skip ``n`` header-type lines after an event record, honouring new obs types."""
        for j in range(start, start + n):
            line = self._line(j, "a special record")
            if _label(line) in ("# / TYPES OF OBSERV", "SYS / # / OBS TYPES"):
                self.types.add_line(line, f"line {j + 1}")

    def _event(self, k: int, flag: int, n: int) -> bool:
        """Skip an event record (flags 2-5) and its ``n`` special records: True if it was one."""
        if flag in _EVENT_FLAGS:
            self.events[flag] = self.events.get(flag, 0) + 1
            self._special_records(k + 1, n)
            self.k = k + 1 + n
            return True
        if flag not in (0, 1, 6):
            raise ValueError(f"line {k + 1}: unknown epoch flag {flag}")
        return False

    def _open_epoch(self, t: float, flag: int, clock: float, k: int) -> _PendingEpoch | None:
        """A new observation epoch (None for a flag-6 cycle-slip record)."""
        if flag == 6:
            return None
        ep = _PendingEpoch(t, flag, [], [], clock, k + 1)
        self.epochs.append(ep)
        return ep

    def _add_sat(self, sat: str, text: str, line_no: int, ep: _PendingEpoch) -> None:
        """Queue one satellite's fixed-width record for the conversion at the end."""
        sysl = sat[0]
        if sysl not in _KNOWN_SYSTEMS:
            self.skipped[sysl] = self.skipped.get(sysl, 0) + 1
            return
        types = self.types.for_system(sysl)
        if not types:
            self.skipped[sysl] = self.skipped.get(sysl, 0) + 1
            return
        width = len(types) * FIELD_WIDTH
        lay = self.rows.layout(types)
        ep.sat_ids.append(sat)
        ep.rows.append(self.rows.add(lay, text.ljust(width)[:width], line_no))

    def run(self) -> None:
        """Scan the body record by record (each handler moves ``self.k`` past its record)."""
        record = self._record_v3 if self.types.v3 else self._record_v2
        while self.k < len(self.lines):
            line = self.lines[self.k]
            if not line.strip():
                self.k += 1
            else:
                record(self.k, line, f"line {self.k + 1}")

    # RINEX 2 ---------------------------------------------------------------
    def _record_v2(self, k: int, line: str, where: str) -> None:
        lines = self.lines
        flag_s, n_s = line[28:29], line[29:32].strip()
        if not flag_s.isdigit() or not n_s.isdigit():
            if _label(line) != "COMMENT":  # a stray comment between epochs is skipped
                raise ValueError(f"{where}: not an epoch record: {line.rstrip()[:40]!r}")
            self.k = k + 1
            return
        flag, n = int(flag_s), int(n_s)
        if self._event(k, flag, n):
            return
        fields = (line[1:3], line[4:6], line[7:9], line[10:12], line[13:15], line[15:26])
        t = self._time(fields, where, four_digit=False)
        clock = _float(line[68:80], where, "receiver clock offset")
        sats: list[str] = []
        j = k
        for m in range(n):
            if m and m % _V2_SATS_PER_LINE == 0:
                j += 1
                line_j = self._line(j, "a satellite-list continuation line")
            else:
                line_j = lines[j]
            c = 32 + 3 * (m % _V2_SATS_PER_LINE)
            sats.append(_sat_id(line_j[c : c + 3], f"line {j + 1}"))
        j += 1
        ep = self._open_epoch(t, flag, clock, k)
        if ep is None:
            self.slips.append(CycleSlipRecord(t, tuple(sats), k + 1))
        n_types = len(self.types.for_system("G") or ())
        per_sat = max(1, -(-n_types // _V2_PER_LINE))
        for sat in sats:
            chunks = [
                self._line(j + q, f"observations of {sat}")[:80].ljust(80) for q in range(per_sat)
            ]
            if ep is not None:
                self._add_sat(sat, "".join(chunks), j + 1, ep)
            j += per_sat
        self.k = j

    # RINEX 3 ---------------------------------------------------------------
    def _record_v3(self, k: int, line: str, where: str) -> None:
        if line[0] != ">":
            raise ValueError(f"{where}: expected an epoch record ('>'), got {line[:20]!r}")
        flag_s, n_s = line[31:32], line[32:35].strip()
        if not flag_s.isdigit() or not n_s.isdigit():
            raise ValueError(f"{where}: bad epoch flag or satellite count {line[29:35]!r}")
        flag, n = int(flag_s), int(n_s)
        if self._event(k, flag, n):
            return
        fields = (line[2:6], line[7:9], line[10:12], line[13:15], line[16:18], line[18:29])
        t = self._time(fields, where, four_digit=True)
        clock = _float(line[41:56], where, "receiver clock offset")
        ep = self._open_epoch(t, flag, clock, k)
        sats: list[str] = []
        for j in range(k + 1, k + 1 + n):
            line_j = self._line(j, "a satellite record")
            if line_j[:1] == ">":
                raise ValueError(
                    f"line {j + 1}: epoch record where satellite {len(sats) + 1} of {n} "
                    f"was expected (line {k + 1} announced {n})"
                )
            sat = _sat_id(line_j[0:3], f"line {j + 1}")
            sats.append(sat)
            if ep is not None:
                self._add_sat(sat, line_j[3:], j + 1, ep)
        if ep is None:
            self.slips.append(CycleSlipRecord(t, tuple(sats), k + 1))
        self.k = k + 1 + n


def _convert(rows: _Rows) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """All rows' fixed-width text -> (columns, values, lli, ssi) over the union of types."""
    columns: list[str] = []
    for lay in rows.layouts:
        columns.extend(t for t in lay if t not in columns)
    shape = (rows.n_rows, len(columns))
    values = np.full(shape, np.nan)
    lli = np.zeros(shape, dtype=np.int8)
    ssi = np.zeros(shape, dtype=np.int8)
    for li, lay in enumerate(rows.layouts):
        texts = rows.text[li]
        if not texts:
            continue
        buf = "".join(texts).encode("ascii", errors="replace")
        cells = np.frombuffer(buf, dtype=f"S{FIELD_WIDTH}").reshape(len(texts), len(lay))
        num = cells.astype("S14")
        blank = np.char.strip(num) == b""
        try:
            v = np.where(blank, b"nan", num).astype(float)
        except ValueError:
            bad = np.zeros(num.shape, dtype=bool)
            for r, c in zip(*np.nonzero(~blank), strict=True):
                try:
                    float(num[r, c])
                except ValueError:
                    bad[r, c] = True
                    break
            _raise_bad_field(rows, li, num, bad, "observation value")
        v[v == 0.0] = np.nan
        chars = cells.view("S1").reshape(len(texts), len(lay), FIELD_WIDTH)
        digits = []
        for pos, what in ((14, "LLI"), (15, "signal strength")):
            d = chars[:, :, pos]
            empty = (d == b" ") | (d == b"")
            bad = ~(empty | ((d >= b"0") & (d <= b"9")))
            if np.any(bad):
                _raise_bad_field(rows, li, d, bad, what)
            digits.append(np.where(empty, b"0", d).astype(np.int8))
        cols = [columns.index(t) for t in lay]
        at = np.ix_(np.asarray(rows.row_of[li]), cols)
        values[at] = v
        lli[at] = digits[0]
        ssi[at] = digits[1]
    return tuple(columns), values, lli, ssi


def _raise_bad_field(
    rows: _Rows, layout: int, cells: np.ndarray, bad: np.ndarray, what: str
) -> None:
    """Raise for the first malformed field of a layout, naming its line."""
    r, c = (int(i[0]) for i in np.nonzero(bad))
    first = rows.line_no[layout][r]
    # RINEX 3 writes one line per satellite; RINEX 2 five fields per line
    line_no = first if rows.v3 else first + c // _V2_PER_LINE
    text = cells[r, c].decode("ascii", errors="replace").strip()
    raise ValueError(f"line {line_no}: bad {what} {text!r} for {rows.layouts[layout][c]}")


def parse_rinex_obs(text: str) -> RinexObs:
    """Parse RINEX 2.10/2.11 or 3.0x observation text (module docstring).

    Raises ``ValueError("line N: <reason>")`` for malformed input."""
    if not isinstance(text, str):
        raise TypeError("parse_rinex_obs takes the file's text (str); use gnss_files.load_obs")
    lines = text.splitlines()
    header, types, body = _parse_header(lines)
    p = _Parser(lines, header, types, body)
    p.run()
    columns, values, lli, ssi = _convert(p.rows)
    epochs = []
    for ep in p.epochs:
        idx = np.asarray(ep.rows, dtype=np.int64)
        v, ll, ss = values[idx], lli[idx], ssi[idx]
        for a in (v, ll, ss):
            a.flags.writeable = False
        epochs.append(
            ObsEpoch(
                t_gps_s=ep.t_gps_s,
                flag=ep.flag,
                sat_ids=tuple(ep.sat_ids),
                obs_types=columns,
                values=v,
                lli=ll,
                ssi=ss,
                rx_clock_offset_s=ep.clock_s,
                line_no=ep.line_no,
            )
        )
    return RinexObs(
        header=header,
        epochs=tuple(epochs),
        obs_types=columns,
        slips=tuple(p.slips),
        events=MappingProxyType(dict(sorted(p.events.items()))),
        skipped=MappingProxyType(dict(sorted(p.skipped.items()))),
    )
