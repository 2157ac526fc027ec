"""SP3 precise orbits (versions a-d) -> :class:`PreciseOrbit`.

Positions: Lagrange interpolation of the tabulated ECEF positions with ``n`` nodes
(default 10, the IGS-customary order 9; fewer when the file has fewer epochs), the window
centred on ``t`` and slid inwards at the ends of the table (never extrapolated):

    p(t) = sum_j L_j(t) p_j,   L_j(t) = prod_{k != j} (t - t_k) / (t_j - t_k)

and the velocity is the derivative of the same interpolant,
``L_j'(t) = sum_{m != j} 1 / (t_j - t_m) prod_{k != j, m} (t - t_k) / (t_j - t_k)``
(finite at the nodes, unlike the ``L_j sum 1/(t - t_k)`` shortcut).  Clock: linear
interpolation between the two bracketing epochs (precise clocks are not smooth enough for
high-order interpolation), drift = its slope.  SP3/IGS clocks exclude the periodic relativistic term,
so, to match ``SatStates.clk_bias_s`` (term included, as broadcast clocks are after the
user's ``F e sqrtA sin E``), ``-2 r.v / c^2`` is added (``add_relativity=True``).  Missing data (position 0.000000 or clock
999999.999999) are NaN; a row whose window touches a missing position is invalid, a row with
a missing clock keeps its position and has a NaN clock.

Positions refer to the satellite's centre of mass (broadcast GPS/Galileo/BeiDou orbits refer
to the antenna phase centre, ~1-2 m apart).  Time tags are converted from the file's time
system (``%c`` line; GPS when absent): GPS and GAL as is, UTC and GLO (= UTC(SU)) plus leap
seconds, TAI - 19 s, BDT + 14 s.  The file's velocity (``V``) records are not used.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from coopnav_mav.core.gnss_time import BDT_MINUS_GPS_S, GPS_EPOCH, leap_seconds_at_utc
from coopnav_mav.core.orbits.base import (
    C_MPS,
    MU_GAL_M3PS2,
    OMEGA_E_WGS84_RPS,
    PerRowStates,
    index_of,
    make_states,
    resolve_ids,
    row_label,
    times_per_row,
)
from coopnav_mav.core.types import SatStates

DEFAULT_NODES = 10
_BAD_CLOCK_US = 999999.0
_TIME_SYSTEMS = ("GPS", "GAL", "UTC", "GLO", "TAI", "BDT", "QZS", "IRN")


def _epoch_line(line: str, where: str) -> _dt.datetime:
    try:
        parts = line[1:].split()
        y, mo, d, h, mi = (int(p) for p in parts[:5])
        sec = float(parts[5])
    except (ValueError, IndexError) as exc:
        raise ValueError(f"{where}: bad SP3 epoch line {line.strip()!r}") from exc
    return _dt.datetime(y, mo, d, h, mi, tzinfo=_dt.UTC) + _dt.timedelta(seconds=sec)


def _to_gps_s(when: _dt.datetime, time_system: str) -> float:
    t = (when - GPS_EPOCH).total_seconds()
    if time_system in ("UTC", "GLO"):
        return t + leap_seconds_at_utc(when)
    if time_system == "TAI":
        return t - 19.0
    if time_system == "BDT":
        return t - BDT_MINUS_GPS_S
    return t


def _sat_id(tok: str) -> str:
    tok = tok.strip() if tok.strip() else tok
    sysl = tok[0] if tok[0].isalpha() else "G"  # SP3-a ids are bare GPS PRNs
    return f"{sysl}{int(tok[1:] if tok[0].isalpha() else tok):02d}"


@dataclass(frozen=True, eq=False)
class PreciseOrbit(PerRowStates):
    """Tabulated precise orbit and clock (an :class:`OrbitSource`); build with
    :func:`parse_sp3`.  ``pos_ecef_m`` is (epochs, satellites, 3), ``clk_bias_s``
    (epochs, satellites), both NaN where the file has no value."""

    epochs_gps_s: np.ndarray
    sat_ids: tuple[str, ...]
    pos_ecef_m: np.ndarray
    clk_bias_s: np.ndarray
    version: str = "d"
    time_system: str = "GPS"
    coord_system: str = ""
    agency: str = ""
    n_nodes: int = DEFAULT_NODES
    add_relativity: bool = True
    _index: dict[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_index", {s: i for i, s in enumerate(self.sat_ids)})

    def __repr__(self) -> str:
        return (
            f"PreciseOrbit(version={self.version!r}, epochs={len(self.epochs_gps_s)}, "
            f"sats={len(self.sat_ids)}, time_system={self.time_system!r}, "
            f"agency={self.agency!r})"
        )

    def coverage(self) -> tuple[float, float]:
        return (float(self.epochs_gps_s[0]), float(self.epochs_gps_s[-1]))

    def with_nodes(self, n_nodes: int) -> PreciseOrbit:
        """The same table interpolated with a different number of nodes."""
        if n_nodes < 2:
            raise ValueError("need at least 2 interpolation nodes")
        return PreciseOrbit(
            self.epochs_gps_s,
            self.sat_ids,
            self.pos_ecef_m,
            self.clk_bias_s,
            self.version,
            self.time_system,
            self.coord_system,
            self.agency,
            n_nodes,
            self.add_relativity,
        )

    def states_at(
        self,
        t_gps_s: float | np.ndarray,
        sat_ids: Sequence[str] | None = None,
        t_label: float | None = None,
    ) -> SatStates:
        """States with one epoch per requested satellite (``t_gps_s`` shape ``(N,)``)."""
        ids = resolve_ids(self.sat_ids, sat_ids)
        t = times_per_row(t_gps_s, len(ids))
        sat = index_of(self._index, ids)
        ep = self.epochs_gps_s
        n_ep = len(ep)
        inside = (sat >= 0) & (t >= ep[0]) & (t <= ep[-1])
        s = np.where(sat >= 0, sat, 0)
        tt = np.where(inside, t, ep[0])
        n = min(self.n_nodes, n_ep)
        k0 = np.clip(np.searchsorted(ep, tt) - n // 2, 0, n_ep - n)
        rows = k0[:, None] + np.arange(n)  # (N, n) epoch indices of each row's window
        nodes = ep[rows]
        vals = self.pos_ecef_m[rows, s[:, None]]  # (N, n, 3)
        w, dw = _lagrange_weights(tt, nodes)
        pos = np.einsum("ij,ijk->ik", w, vals)
        vel = np.einsum("ij,ijk->ik", dw, vals)

        i = np.clip(np.searchsorted(ep, tt, side="right") - 1, 0, max(n_ep - 2, 0))
        j = np.minimum(i + 1, n_ep - 1)
        span = ep[j] - ep[i]
        frac = np.where(span > 0, (tt - ep[i]) / np.where(span > 0, span, 1.0), 0.0)
        c_i, c_j = self.clk_bias_s[i, s], self.clk_bias_s[j, s]
        # at a tabulated epoch the neighbour's value is irrelevant (and may be missing)
        clk = np.where(frac == 0.0, c_i, np.where(frac == 1.0, c_j, c_i + frac * (c_j - c_i)))
        drift = np.where(span > 0, (c_j - c_i) / np.where(span > 0, span, 1.0), np.nan)
        if self.add_relativity:
            rel, rel_rate = _relativity(pos, vel)
            clk, drift = clk + rel, drift + rel_rate
        return make_states(row_label(t, t_label), ids, pos, vel, clk, drift, inside)


def _relativity(pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Periodic relativistic clock term ``-2 r.v / c^2`` and its rate
    ``-2 (|v_i|^2 - mu / r) / c^2`` (two-body acceleration; ``v_i`` inertial velocity)."""
    rel = -2.0 * np.einsum("ij,ij->i", pos, vel) / C_MPS**2
    v_i = vel + np.cross([0.0, 0.0, OMEGA_E_WGS84_RPS], pos)
    r = np.linalg.norm(pos, axis=1)
    rate = -2.0 * (np.einsum("ij,ij->i", v_i, v_i) - MU_GAL_M3PS2 / r) / C_MPS**2
    return rel, rate


def _lagrange_weights(t: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange basis values ``L_j(t)`` and derivatives ``L_j'(t)``, each (N, n)."""
    n = nodes.shape[1]
    eye = np.eye(n, dtype=bool)
    diff = nodes[:, :, None] - nodes[:, None, :]  # t_j - t_k
    diff = np.where(eye, 1.0, diff)
    ratio = (t[:, None, None] - nodes[:, None, :]) / diff  # (t - t_k) / (t_j - t_k)
    ratio = np.where(eye, 1.0, ratio)
    w = np.prod(ratio, axis=2)
    # product over k excluding k == m, for every (j, m): replace column m by 1
    excl = np.where(eye[None, None, :, :], 1.0, ratio[:, :, None, :])  # (N, j, m, k)
    partial = np.prod(excl, axis=3)  # (N, j, m)
    inv = np.where(eye, 0.0, 1.0 / diff)
    dw = np.sum(inv * partial, axis=2)
    return w, dw


def parse_sp3(text: str, n_nodes: int = DEFAULT_NODES) -> PreciseOrbit:
    """Parse SP3-a/b/c/d text (all systems' ``P`` records).  ``ValueError`` with a one-line
    reason if it is not SP3 or holds no epoch."""
    if not isinstance(text, str):
        raise TypeError("parse_sp3 takes the file's text (str); use gnss_files.load_sp3")
    lines = text.splitlines()
    if (
        not lines
        or not lines[0].startswith("#")
        or lines[0][1:2] not in "abcd"
        or len(lines[0]) < 3
    ):
        raise ValueError("not an SP3 file (first line must start with '#a'..'#d')")
    head = lines[0]
    version = head[1]
    coord = head[46:51].strip()
    agency = head[56:60].strip()
    header_ids: list[str] = []
    time_system = "GPS"
    seen_tc = False
    epochs: list[float] = []
    rows: list[dict[str, tuple[float, float, float, float]]] = []
    for k, line in enumerate(lines[1:], start=2):
        where = f"line {k}"
        tag = line[:2]
        if tag == "+ " and not epochs:
            body = line[9:60]
            for c in range(0, len(body) - 2, 3):
                tok = body[c : c + 3]
                if tok.strip() and tok.strip() != "0" and tok.strip() != "00":
                    header_ids.append(_sat_id(tok))
        elif tag == "%c" and not seen_tc:
            seen_tc = True
            ts = line[9:12].strip().upper()
            if ts in _TIME_SYSTEMS:
                time_system = ts
        elif line.startswith("*"):
            epochs.append(_to_gps_s(_epoch_line(line, where), time_system))
            rows.append({})
        elif line.startswith("P") and epochs:
            try:
                sid = _sat_id(line[1:4])
                x, y, z = (float(line[c : c + 14]) for c in (4, 18, 32))
                clk_s = line[46:60].strip()
                clk = float(clk_s) if clk_s else _BAD_CLOCK_US
            except ValueError as exc:
                raise ValueError(f"{where}: bad SP3 position record {line[:60]!r}") from exc
            rows[-1][sid] = (x, y, z, clk)
        elif line.startswith("EOF"):
            break
    if not epochs:
        raise ValueError("SP3 text has no epoch ('*') records")
    ids = list(dict.fromkeys(header_ids))
    for r in rows:
        for s in r:
            if s not in ids:
                ids.append(s)
    order = np.argsort(epochs, kind="stable")
    ep = np.asarray(epochs, dtype=float)[order]
    if np.any(np.diff(ep) <= 0):
        raise ValueError("SP3 epochs are not strictly increasing (duplicate epoch?)")
    col = {s: i for i, s in enumerate(ids)}
    pos = np.full((len(ep), len(ids), 3), np.nan)
    clk = np.full((len(ep), len(ids)), np.nan)
    for e_out, e_in in enumerate(order):
        for s, (x, y, z, c) in rows[e_in].items():
            i = col[s]
            if not (x == 0.0 and y == 0.0 and z == 0.0):
                pos[e_out, i] = (x * 1e3, y * 1e3, z * 1e3)
            if abs(c) < _BAD_CLOCK_US:
                clk[e_out, i] = c * 1e-6
    for a in (ep, pos, clk):
        a.flags.writeable = False
    return PreciseOrbit(ep, tuple(ids), pos, clk, version, time_system, coord, agency, n_nodes)
