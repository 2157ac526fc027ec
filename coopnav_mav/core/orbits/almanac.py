"""GPS almanacs (YUMA and SEM text) -> :class:`AlmanacOrbit`.

An almanac is a reduced Keplerian ephemeris (no harmonic corrections, ``dn = IDOT = 0``,
``af2 = 0``) referred to ``toa``; it is evaluated with the broadcast model of
:mod:`.kepler` (``toe = toc = toa``, GPS ``mu`` and ``OMEGA_E``, relativistic clock term
included), which IS-GPS-200 20.3.3.5.2.1 prescribes.  Accuracy is kilometres, good for
visibility and geometry planning, not for ranging.

Units: YUMA gives radians and the full inclination; SEM gives semicircles and the
inclination offset ``delta_i`` from 0.30 semicircles (54 deg).

Week numbers in both formats are 10 bits (mod 1024).  ``week_hint`` is a reference
``t_gps_s``: the week is unwrapped to the 1024-week era that puts ``toa`` nearest to it.
Without a hint the week is taken as written (era 0 for 10-bit values, as GPSTk does), which
is almost certainly wrong for modern data: pass a hint.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from coopnav_mav.core.constants import SECONDS_PER_WEEK
from coopnav_mav.core.orbits.base import (
    MU_GPS_M3PS2,
    OMEGA_E_WGS84_RPS,
    PerRowStates,
    empty_states,
    make_states,
    resolve_ids,
    row_label,
    times_per_row,
)
from coopnav_mav.core.orbits.kepler import KeplerRecords, kepler_states
from coopnav_mav.core.orbits.select import RecordSelector
from coopnav_mav.core.types import SatStates

ALMANAC_HALF_WINDOW_S = 7 * 86400.0
"""An almanac is used up to a week either side of toa (errors grow to ~10 km by then)."""

_YUMA_KEYS = {
    "id": "prn",
    "health": "health",
    "eccentricity": "ecc",
    "time of applicability": "toa",
    "orbital inclination": "i0",
    "rate of right ascen": "omega_dot",
    "sqrt(a)": "sqrt_a",
    "right ascen at week": "omega0",
    "argument of perigee": "argp",
    "mean anom": "m0",
    "af0": "af0",
    "af1": "af1",
    "week": "week",
}


def resolve_week(week: int, toa_s: float, week_hint: float | None) -> int:
    """Full GPS week of a 10-bit almanac week (see module docstring)."""
    if week_hint is None:
        return int(week)
    w10 = int(week) % 1024
    ref_weeks = (float(week_hint) - toa_s) / SECONDS_PER_WEEK
    k = round((ref_weeks - w10) / 1024.0)
    return w10 + 1024 * max(k, 0)


@dataclass(frozen=True, eq=False)
class AlmanacOrbit(PerRowStates):
    """GPS almanac orbits (an :class:`OrbitSource`); build with :func:`parse_yuma` or
    :func:`parse_sem`.  ``records.toe_gps_s`` holds each toa as GPS seconds."""

    records: KeplerRecords
    fmt: str = "yuma"
    exclude_unhealthy: bool = True
    sat_ids: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        half = self.records.half_window_s
        if self.exclude_unhealthy:
            half = np.where(self.records.health != 0, -1.0, half)
        sel = RecordSelector(
            self.records.sat_ids, self.records.toe_gps_s, half, self.records.preference
        )
        object.__setattr__(self, "_sel", sel)
        object.__setattr__(self, "sat_ids", sel.sat_ids)

    def __repr__(self) -> str:
        weeks = sorted({int(t // SECONDS_PER_WEEK) for t in self.records.toe_gps_s})
        return f"AlmanacOrbit(fmt={self.fmt!r}, records={len(self.records)}, weeks={weeks})"

    @property
    def week(self) -> int:
        """Full GPS week of the (first) almanac reference time."""
        return int(self.records.toe_gps_s[0] // SECONDS_PER_WEEK)

    def coverage(self) -> tuple[float, float]:
        return self._sel.coverage

    def states_at(
        self,
        t_gps_s: float | np.ndarray,
        sat_ids: Sequence[str] | None = None,
        t_label: float | None = None,
    ) -> SatStates:
        """States with one epoch per requested satellite (``t_gps_s`` shape ``(N,)``)."""
        ids = resolve_ids(self.sat_ids, sat_ids)
        t = times_per_row(t_gps_s, len(ids))
        label = row_label(t, t_label)
        if not ids:
            return empty_states(label, ids)
        idx = np.array([self._sel.index.get(s, -1) for s in ids], dtype=np.int64)
        rows = self._sel.select(idx, t)
        n = len(ids)
        pos, vel = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        clk, drift = np.full(n, np.nan), np.full(n, np.nan)
        m = np.flatnonzero(rows >= 0)
        if len(m):
            pos[m], vel[m], clk[m], drift[m] = kepler_states(self.records.take(rows[m]), t[m])
        return make_states(label, ids, pos, vel, clk, drift, rows >= 0)


def _records(entries: list[dict[str, float]], half_window_s: float) -> KeplerRecords:
    zero = [0.0] * len(entries)
    cols: dict[str, list] = {
        "toe_gps_s": [e["toa_gps_s"] for e in entries],
        "toe_sow_s": [e["toa"] for e in entries],
        "toc_gps_s": [e["toa_gps_s"] for e in entries],
        "af0_s": [e["af0"] for e in entries],
        "af1_sps": [e["af1"] for e in entries],
        "af2_sps2": zero,
        "sqrt_a_sqrtm": [e["sqrt_a"] for e in entries],
        "ecc": [e["ecc"] for e in entries],
        "i0_rad": [e["i0"] for e in entries],
        "omega0_rad": [e["omega0"] for e in entries],
        "argp_rad": [e["argp"] for e in entries],
        "m0_rad": [e["m0"] for e in entries],
        "delta_n_rps": zero,
        "idot_rps": zero,
        "omega_dot_rps": [e["omega_dot"] for e in entries],
        "cuc_rad": zero,
        "cus_rad": zero,
        "crc_m": zero,
        "crs_m": zero,
        "cic_rad": zero,
        "cis_rad": zero,
        "tgd_s": zero,
        "health": [e["health"] for e in entries],
        "iode": zero,
        "half_window_s": [half_window_s] * len(entries),
        "preference": [2.0 * (e["health"] != 0) for e in entries],
        "mu_m3ps2": [MU_GPS_M3PS2] * len(entries),
        "omega_e_rps": [OMEGA_E_WGS84_RPS] * len(entries),
        "geo": [False] * len(entries),
    }
    order = sorted(range(len(entries)), key=lambda i: (entries[i]["prn"], entries[i]["toa_gps_s"]))
    sats = [f"G{int(entries[i]['prn']):02d}" for i in order]
    cols = {k: [v[i] for i in order] for k, v in cols.items()}
    return KeplerRecords.from_columns(sats, cols)


def _float(s: str, where: str) -> float:
    try:
        return float(s.replace("D", "E"))
    except ValueError as exc:
        raise ValueError(f"{where}: bad number {s!r}") from exc


def parse_yuma(
    text: str,
    week_hint: float | None = None,
    *,
    half_window_s: float = ALMANAC_HALF_WINDOW_S,
    exclude_unhealthy: bool = True,
) -> AlmanacOrbit:
    """Parse a YUMA almanac (``key: value`` blocks, one per PRN).  ``week_hint``: reference
    ``t_gps_s`` resolving the 10-bit week (module docstring)."""
    if not isinstance(text, str):
        raise TypeError("parse_yuma takes the file's text (str); use gnss_files.load_almanac")
    entries: list[dict[str, float]] = []
    cur: dict[str, float] = {}
    for k, line in enumerate(text.splitlines(), start=1):
        if ":" not in line:
            continue
        key, _, value = line.partition(":")
        key = key.strip().lower()
        name = next((v for p, v in _YUMA_KEYS.items() if key.startswith(p)), None)
        if name is None:
            continue
        if name == "prn" and cur:
            entries.append(cur)
            cur = {}
        cur[name] = _float(value.strip(), f"line {k}")
    if cur:
        entries.append(cur)
    need = set(_YUMA_KEYS.values())
    if not entries:
        raise ValueError("not a YUMA almanac (no 'ID:' blocks)")
    for e in entries:
        missing = need - set(e)
        if missing:
            raise ValueError(f"YUMA block for PRN {e.get('prn', '?')} lacks {sorted(missing)}")
        e["week_full"] = resolve_week(int(e["week"]), e["toa"], week_hint)
        e["toa_gps_s"] = e["week_full"] * SECONDS_PER_WEEK + e["toa"]
    return AlmanacOrbit(_records(entries, half_window_s), "yuma", exclude_unhealthy)


def parse_sem(
    text: str,
    week_hint: float | None = None,
    *,
    half_window_s: float = ALMANAC_HALF_WINDOW_S,
    exclude_unhealthy: bool = True,
) -> AlmanacOrbit:
    """Parse a SEM almanac: header (record count + title; week and toa), then per record
    PRN, SVN, URA, (e, delta_i, OmegaDot), (sqrtA, Omega0, omega), (M0, af0, af1), health,
    configuration; angles in semicircles."""
    if not isinstance(text, str):
        raise TypeError("parse_sem takes the file's text (str); use gnss_files.load_almanac")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if len(lines) < 3:
        raise ValueError("not a SEM almanac (too short)")
    try:
        int(lines[0].split()[0])
        week_s, toa_s = lines[1].split()[:2]
        week, toa = int(week_s), float(toa_s)
    except (ValueError, IndexError) as exc:
        raise ValueError("not a SEM almanac (header must be 'count title' / 'week toa')") from exc
    tokens = " ".join(lines[2:]).split()
    if len(tokens) % 14:
        raise ValueError(f"SEM body has {len(tokens)} values, not a multiple of 14 per record")
    full = resolve_week(week, toa, week_hint)
    pi = np.pi
    entries = []
    for r in range(len(tokens) // 14):
        v = [_float(x, f"record {r + 1}") for x in tokens[14 * r : 14 * (r + 1)]]
        entries.append(
            {
                "prn": v[0],
                "ecc": v[3],
                "i0": (0.30 + v[4]) * pi,
                "omega_dot": v[5] * pi,
                "sqrt_a": v[6],
                "omega0": v[7] * pi,
                "argp": v[8] * pi,
                "m0": v[9] * pi,
                "af0": v[10],
                "af1": v[11],
                "health": v[12],
                "toa": toa,
                "toa_gps_s": full * SECONDS_PER_WEEK + toa,
            }
        )
    if not entries:
        raise ValueError("SEM almanac has no records")
    return AlmanacOrbit(_records(entries, half_window_s), "sem", exclude_unhealthy)
