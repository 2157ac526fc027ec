"""The orbit-source contract and the constants shared by every orbit model.

An orbit source answers one question: where is each satellite, and what is its clock
offset, at GPS time ``t_gps_s``?  Positions are in the ECEF frame *of that instant*
(WGS-84 / ITRF-like; PZ-90 and IGS frames are treated as identical, their differences being
decimetres).

Every concrete source here also offers ``states_at(t_gps_s_per_row, sat_ids)``, the same
evaluation with one epoch per requested satellite, so that the light-time solver can
evaluate all satellites at their own transmit instants in one vectorised call.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

# re-exported (``X as X``) so the orbit modules keep one import line for their constants
from coopnav_mav.core.constants import C_MPS as C_MPS
from coopnav_mav.core.constants import OMEGA_E_BDS_RPS as OMEGA_E_BDS_RPS
from coopnav_mav.core.constants import OMEGA_E_WGS84_RPS as OMEGA_E_WGS84_RPS
from coopnav_mav.core.types import SatStates

MU_GPS_M3PS2 = 3.986005e14
"""Earth gravitational parameter as IS-GPS-200 fixes it (not the WGS-84 G84 value)."""

MU_GAL_M3PS2 = 3.986004418e14
"""Earth gravitational parameter of the Galileo OS SIS ICD and the BDS ICD (CGCS2000)."""

MU_GLO_M3PS2 = 3.9860044e14
"""Earth gravitational parameter of PZ-90.02/PZ-90.11 (GLONASS ICD 2008)."""


@runtime_checkable
class OrbitSource(Protocol):
    """Anything that gives satellite states at a GPS instant.

    ``states(t)`` returns one row per requested satellite (all of ``sat_ids`` by default),
    in the requested order.  Rows that no ephemeris covers (unknown id, outside the fit
    interval, missing samples) are NaN with ``valid=False`` -- never an exception, because a
    receiver asking for a satellite it has just acquired is a normal event, not an error.
    """

    sat_ids: tuple[str, ...]

    def states(self, t_gps_s: float, sat_ids: Sequence[str] | None = None) -> SatStates: ...

    def coverage(self) -> tuple[float, float]: ...


class PerRowStates:
    """Mixin for sources built on ``states_at`` (one epoch per row): ``states(t)`` is
    ``states_at`` with every requested row at the same instant."""

    __slots__ = ()

    def states(self, t_gps_s: float, sat_ids: Sequence[str] | None = None) -> SatStates:
        ids = resolve_ids(self.sat_ids, sat_ids)  # type: ignore[attr-defined]
        t = np.full(len(ids), float(t_gps_s))
        return self.states_at(t, ids, t_label=float(t_gps_s))  # type: ignore[attr-defined]


def resolve_ids(own: tuple[str, ...], sat_ids: Sequence[str] | None) -> tuple[str, ...]:
    """The requested ids as a tuple (all of ``own`` when ``sat_ids`` is None).

    A bare string is refused because iterating ``"G05"`` would silently ask for three
    nonsense satellites."""
    if sat_ids is None:
        return own
    if isinstance(sat_ids, str):
        raise TypeError("sat_ids must be a sequence of ids such as ('G05',), not a string")
    return tuple(sat_ids)


def index_of(lookup: dict[str, int], ids: tuple[str, ...]) -> np.ndarray:
    """Row index of each id in a source's table, -1 for ids the source does not know."""
    return np.fromiter((lookup.get(s, -1) for s in ids), dtype=np.int64, count=len(ids))


def times_per_row(t_gps_s: float | np.ndarray, n: int) -> np.ndarray:
    """Broadcast a scalar epoch (or check a per-row epoch array) to shape ``(n,)``."""
    t = np.asarray(t_gps_s, dtype=float)
    if t.ndim == 0:
        return np.full(n, float(t))
    if t.shape != (n,):
        raise ValueError(f"need one epoch per satellite: got shape {t.shape} for {n} ids")
    return t


def row_label(t: np.ndarray, t_label: float | None) -> float:
    """The scalar epoch stored in ``SatStates.t_gps_s`` for a per-row evaluation: the given
    label, else the first row's epoch."""
    if t_label is not None:
        return float(t_label)
    return float(t[0]) if len(t) else float("nan")


def make_states(
    t_gps_s: float,
    ids: tuple[str, ...],
    pos_ecef_m: np.ndarray,
    vel_ecef_mps: np.ndarray,
    clk_bias_s: np.ndarray,
    clk_drift_sps: np.ndarray,
    valid: np.ndarray,
) -> SatStates:
    """Pack arrays into :class:`SatStates`, blanking invalid rows to NaN so that a caller
    who forgets to look at ``valid`` gets NaN out, not a plausible-looking wrong number."""
    valid = np.asarray(valid, dtype=bool) & np.all(np.isfinite(pos_ecef_m), axis=1)
    pos = np.where(valid[:, None], pos_ecef_m, np.nan)
    vel = np.where(valid[:, None], vel_ecef_mps, np.nan)
    clk = np.where(valid, clk_bias_s, np.nan)
    drift = np.where(valid, clk_drift_sps, np.nan)
    for a in (pos, vel, clk, drift, valid):
        a.flags.writeable = False
    return SatStates(
        t_gps_s=float(t_gps_s),
        sat_ids=ids,
        pos_ecef_m=pos,
        vel_ecef_mps=vel,
        clk_bias_s=clk,
        clk_drift_sps=drift,
        valid=valid,
    )


def empty_states(t_gps_s: float, ids: tuple[str, ...]) -> SatStates:
    """All-invalid states for ``ids``."""
    n = len(ids)
    nan3 = np.full((n, 3), np.nan)
    nan1 = np.full(n, np.nan)
    return make_states(t_gps_s, ids, nan3, nan3, nan1, nan1, np.zeros(n, dtype=bool))
