"""The UAV's predicted track: where it will be over the next seconds, and how far off that
may be.

Two sources, in the planner's local ENU frame (metres):

* **velocity**: ``r(tau) = r0 + v tau``, the estimate's velocity extrapolated, with a spread
  ``s(tau) = k sigma_v tau + a_max tau^2 / 2`` (``sigma_v`` the velocity's largest
  horizontal sigma, ``a_max`` the largest acceleration the UAV is assumed to make): where
  the UAV can be if it turns or brakes as hard as that;
* **mission**: the UAV's published waypoints (:class:`~coopnav_mav.core.types.Mission`), a
  polyline it follows.  The UAV is placed on it at the point nearest its estimate among
  the legs flown roughly along its velocity (a racetrack's two sides lie metres apart: the
  nearest point alone would put it on the wrong one), then advanced along it at its speed
  (the larger of the estimate's and the mission's cruise speed).  Its spread is the
  mission's cross-track tolerance (how far the UAV strays from the line).

A prediction is a polyline of points at times ``tau`` with a spread each; the keep-out zone
swept over it is :class:`~coopnav_mav.core.planner.keepout.Zone`.  Everything is vectorised
over the prediction's samples and the path's legs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_EPS = 1e-9


@dataclass(frozen=True, slots=True, eq=False)
class Track:
    """A predicted track over a horizon.

    ``pos_enu_m`` ``(T, 3)`` at ``times_s`` ``(T,)`` (seconds from now, increasing, the
    first 0): where the UAV is expected, for scoring a plan.  ``sweep_enu_m`` ``(Q, 2)``
    with ``sweep_spread_m`` ``(Q,)``: a polyline that holds every place the UAV may be over
    the horizon give or take the spread at each vertex, for the swept keep-out zone.
    ``source``: ``velocity`` or ``mission``."""

    times_s: np.ndarray
    pos_enu_m: np.ndarray
    spread_m: np.ndarray
    sweep_enu_m: np.ndarray
    sweep_spread_m: np.ndarray
    source: str

    def at(self, times_s: np.ndarray) -> np.ndarray:
        """Positions ``(J, 3)`` at ``times_s`` (linear between samples, held after the last)."""
        tq = np.asarray(times_s, dtype=float)
        return np.column_stack(
            [np.interp(tq, self.times_s, self.pos_enu_m[:, i]) for i in range(3)]
        )


def sample_times(horizon_s: float, step_s: float) -> np.ndarray:
    """``0, step, 2 step, ..., horizon`` (the last sample at the horizon exactly)."""
    n = max(int(np.ceil(horizon_s / step_s - 1e-9)), 1)
    return np.minimum(np.arange(n + 1) * step_s, horizon_s)


def from_velocity(
    pos_enu_m: np.ndarray,
    vel_enu_mps: np.ndarray,
    times_s: np.ndarray,
    sigma_vel_mps: float = 0.0,
    accel_mps2: float = 0.0,
    k_sigma: float = 3.0,
) -> Track:
    """Constant-velocity extrapolation (module docstring)."""
    r0 = np.asarray(pos_enu_m, dtype=float)
    v = np.asarray(vel_enu_mps, dtype=float)
    t = np.asarray(times_s, dtype=float)
    pos = r0[None, :] + t[:, None] * v[None, :]
    spread = k_sigma * float(sigma_vel_mps) * t + 0.5 * float(accel_mps2) * t * t
    return Track(t, pos, spread, pos[:, :2].copy(), spread.copy(), "velocity")


def _legs(path_enu_m: np.ndarray, cyclic: bool) -> tuple[np.ndarray, np.ndarray]:
    """The path's legs: starts ``(L, 3)`` and ends ``(L, 3)`` (the closing one if cyclic)."""
    P = np.asarray(path_enu_m, dtype=float)
    if len(P) == 1:  # a loiter point: one leg that goes nowhere
        return P, P
    if cyclic:
        return P, np.roll(P, -1, axis=0)
    return P[:-1], P[1:]


def locate(
    path_enu_m: np.ndarray, cyclic: bool, pos_enu_m: np.ndarray, vel_enu_mps: np.ndarray
) -> tuple[int, float]:
    """``(leg, fraction)`` of the point of the path where the UAV is taken to be: the nearest
    (horizontally) among the legs flown within 90 deg of its horizontal velocity, or the
    nearest of all when it hardly moves or no leg qualifies."""
    a, b = _legs(path_enu_m, cyclic)
    p = np.asarray(pos_enu_m, dtype=float)[:2]
    ab = (b - a)[:, :2]
    L2 = np.einsum("ij,ij->i", ab, ab)
    f = np.clip(np.einsum("ij,ij->i", p - a[:, :2], ab) / np.maximum(L2, _EPS), 0.0, 1.0)
    d = np.hypot(*(a[:, :2] + f[:, None] * ab - p).T)
    v = np.asarray(vel_enu_mps, dtype=float)[:2]
    if float(np.hypot(*v)) > 0.5:
        along = ab @ v
        d = np.where(along > 0, d, d + 1e6)
    i = int(np.argmin(d))
    return i, float(f[i])


def _unrolled(path_enu_m: np.ndarray, cyclic: bool, leg: int):
    """The legs from ``leg`` on, in flying order (a cyclic path once round): starts, ends,
    lengths and the distance at each leg's start."""
    a, b = _legs(path_enu_m, cyclic)
    L = len(a)
    order = (leg + np.arange(L)) % L if cyclic else np.arange(leg, L)
    A, B = a[order], b[order]
    lens = np.linalg.norm((B - A)[:, :2], axis=1)
    return A, B, lens, np.concatenate(([0.0], np.cumsum(lens)))


def along_path(
    path_enu_m: np.ndarray, cyclic: bool, leg: int, frac: float, dist_m: np.ndarray
) -> np.ndarray:
    """Points ``(J, 3)`` at distances ``dist_m`` (>= 0) along the path from ``(leg, frac)``;
    a cyclic path goes round again, one that does not ends at its last waypoint."""
    A, B, lens, cum = _unrolled(path_enu_m, cyclic, leg)
    s = np.asarray(dist_m, dtype=float) + frac * lens[0]
    total = cum[-1]
    if total <= _EPS:
        return np.repeat(A[:1], len(s), axis=0)
    s = np.mod(s, total) if cyclic else np.minimum(s, total)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lens) - 1)
    u = np.where(lens[k] > _EPS, (s - cum[k]) / np.maximum(lens[k], _EPS), 0.0)
    return A[k] + np.clip(u, 0.0, 1.0)[:, None] * (B[k] - A[k])


def path_between(
    path_enu_m: np.ndarray, cyclic: bool, leg: int, frac: float, length_m: float
) -> np.ndarray:
    """The path's polyline ``(Q, 2)`` from ``(leg, frac)`` over ``length_m`` (the whole
    loop at most, or to the last waypoint): its start, the waypoints passed, its end."""
    A, B, lens, cum = _unrolled(path_enu_m, cyclic, leg)
    total = cum[-1]
    s0 = frac * lens[0]
    s1 = s0 + max(float(length_m), 0.0)
    if cyclic:
        s1 = min(s1, s0 + total)
        laps = int(np.ceil(s1 / max(total, _EPS))) if total > _EPS else 1
        verts = np.concatenate([cum[1:] + i * total for i in range(max(laps, 1))])
    else:
        s1 = min(s1, total)
        verts = cum[1:]
    inner = verts[(verts > s0) & (verts < s1)]
    s = np.concatenate(([s0], inner, [s1]))
    return along_path(path_enu_m, cyclic, leg, 0.0, s)[:, :2]


def from_mission(
    path_enu_m: np.ndarray,
    cyclic: bool,
    pos_enu_m: np.ndarray,
    vel_enu_mps: np.ndarray,
    times_s: np.ndarray,
    speed_mps: float = float("nan"),
    cross_track_m: float = 5.0,
    speed_margin: float = 0.5,
) -> Track:
    """The UAV advanced along its mission's waypoints (module docstring).

    Expected positions: at the larger of the estimate's speed and the mission's cruise
    speed (NaN: unknown).  The sweep: the path from the UAV's place on it over that speed
    times ``1 + speed_margin`` times the horizon -- a faster UAV is still on it -- and the
    UAV's estimate itself (its first vertex: the UAV may be off the path now), each vertex
    with the mission's cross-track tolerance as its spread."""
    t = np.asarray(times_s, dtype=float)
    r0 = np.asarray(pos_enu_m, dtype=float)
    v_est = float(np.hypot(*np.asarray(vel_enu_mps, dtype=float)[:2]))
    v = max(v_est, float(speed_mps) if np.isfinite(speed_mps) else 0.0)
    leg, frac = locate(path_enu_m, cyclic, r0, vel_enu_mps)
    pts = along_path(path_enu_m, cyclic, leg, frac, v * t)
    pts[0] = r0
    sweep = np.vstack(
        (r0[None, :2], path_between(path_enu_m, cyclic, leg, frac, v * (1 + speed_margin) * t[-1]))
    )
    spread = np.full(len(t), float(cross_track_m))
    return Track(t, pts, spread, sweep, np.full(len(sweep), float(cross_track_m)), "mission")
