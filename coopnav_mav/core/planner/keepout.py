"""The keep-out zone: no UGV within ``R`` (horizontal) of the UAV's best-known position.

The paper (Eq. 15-17) moves a next position that falls inside the circle onto it through
``m = dN / dE``, ``E' = sign(E) sqrt(R^2 / (m^2 + 1))``, ``N' = m N``.  As printed that is
ill-posed: Eq. 17 scales the *current* north coordinate instead of ``m E'``, the circle is
not centred on the UAV, and ``sign(E)`` picks the wrong half-plane when the UGV and the
UAV do not straddle the origin.  The intent, which this module implements in the UAV-centred
horizontal plane for every quadrant, is:

* the UGV goes to the point nearest its goal ``g`` among those it can reach legally,
  ``F = {x : |x - p| <= d, |x - c| >= R}`` (``p`` now, ``c`` the UAV, ``d`` the step);
* so a step that stays outside the circle is kept; one that ends inside is replaced by
  ``g`` moved radially onto the circle (along the UAV-UGV line) when that is within a step,
  else by the reachable end of the circle's arc on ``g``'s side: the UGV slides along the
  boundary toward its goal, a full step at a time, and stops at the boundary point nearest
  it (the paper's Fig. 11);
* a UGV that is already inside (the UAV came to it) backs straight out by a full step, or
  reaches the circle in this step if it can.

Because ``p`` is in ``F`` whenever it is outside the circle, ``|x - g| <= |p - g|``: the
correction never takes the UGV further from its goal.

Geometry only at the epochs: a chord between two points on or outside the circle can dip
inside it by its sagitta, ``d^2 / (8 R)`` (1.8 mm for 1 m and 70 m), which we ignore.

Also here: :class:`Zone`, the keep-out swept over the UAV's predicted track (the companion's
safety rule and the ``feasible`` planner's), with the range's evidence of the UAV's distance
joined to the estimate's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

_EPS_M = 1e-9


def _unit(v: np.ndarray) -> tuple[np.ndarray, float]:
    n = float(np.hypot(v[0], v[1]))
    return (v / n if n > _EPS_M else np.zeros(2)), n


def _circle_intersections(c: np.ndarray, R: float, p: np.ndarray, d: float) -> list[np.ndarray]:
    """Intersections of circle (c, R) with circle (p, d); empty when they do not cross."""
    e, D = _unit(p - c)
    if D <= _EPS_M or D > R + d or D < abs(R - d):
        return []
    a = (R * R - d * d + D * D) / (2.0 * D)
    h = np.sqrt(max(R * R - a * a, 0.0))
    perp = np.array([-e[1], e[0]])
    base = c + a * e
    return [base + h * perp, base - h * perp]


def resolve_keepout(
    pos_ugv_en_m: np.ndarray,
    goal_en_m: np.ndarray,
    center_en_m: np.ndarray,
    radius_m: float,
    d_m: float,
) -> tuple[np.ndarray, str]:
    """Next horizontal UGV position: the point of ``F`` nearest ``goal`` (E/N metres).

    ``goal`` may be a desired next position (greedy) or a far target (regional); without
    the zone the answer is the step of at most ``d`` toward it.  The minimiser of
    ``|x - g|`` over ``F`` is ``g``'s step if that is legal, else on ``F``'s boundary: at the
    point of the circle nearest ``g`` (``g`` moved radially onto it), at the point of the
    step circle nearest ``g``, or at an end of an arc, where the two circles cross; the
    nearest valid one of these is the answer.  Returns it and a reason ("" if unchanged)."""
    p = np.asarray(pos_ugv_en_m, dtype=float)[:2]
    g = np.asarray(goal_en_m, dtype=float)[:2]
    c = np.asarray(center_en_m, dtype=float)[:2]
    R, d = float(radius_m), float(d_m)
    ug_p, ng_p = _unit(g - p)
    q = p + min(d, ng_p) * ug_p  # nearest point of the step disc to g
    if R <= 0.0 or np.hypot(*(q - c)) >= R:
        return q, ""
    up, rp = _unit(p - c)
    if rp + d < R:
        # Deep inside: the fastest way out is radial.  On top of the UAV any way is radial;
        # take the goal's direction (or east) so the choice is deterministic.
        if rp <= _EPS_M:
            up = ug_p if ug_p.any() else np.array([1.0, 0.0])
        return p + d * up, "inside keep-out zone: backing out"
    ug_c, rg = _unit(g - c)
    if rg <= _EPS_M:  # goal on the UAV: radial direction undefined, use the UGV's own
        ug_c = up if up.any() else np.array([1.0, 0.0])
    cands: list[np.ndarray] = []
    g1 = c + R * ug_c  # g moved onto the circle along the UAV-g line
    if np.hypot(*(g1 - p)) <= d * (1.0 + 1e-12):
        cands.append(g1)
    cands.extend(_circle_intersections(c, R, p, d))
    if ng_p > _EPS_M:
        g3 = p + d * ug_p  # full step toward g, if that clears the circle
        if np.hypot(*(g3 - c)) >= R:
            cands.append(g3)
    if not cands:  # only when p sits numerically on the circle: hold
        return (p.copy() if rp >= R else c + R * up), "keep-out zone: holding on boundary"
    dist = [float(np.hypot(*(x - g))) for x in cands]
    return cands[int(np.argmin(dist))], "keep-out zone: moved onto the boundary"


def outside_keepout(points_en_m: np.ndarray, center_en_m: np.ndarray, radius_m: float):
    """Horizontal distance of each point ``(M, 2+)`` from the UAV minus the radius (>= 0 ok)."""
    P = np.atleast_2d(np.asarray(points_en_m, dtype=float))[:, :2]
    c = np.asarray(center_en_m, dtype=float)[:2]
    return np.hypot(P[:, 0] - c[0], P[:, 1] - c[1]) - float(radius_m)


def arc_points_within(
    pos_ugv_en_m: np.ndarray,
    center_en_m: np.ndarray,
    radius_m: float,
    reach_m: float,
    spacing_m: float,
) -> np.ndarray:
    """Points on the keep-out circle within straight distance ``reach_m`` of the UGV, about
    ``spacing_m`` apart along the arc ``(K, 2)`` (the boundary is where optima often lie)."""
    p = np.asarray(pos_ugv_en_m, dtype=float)[:2]
    c = np.asarray(center_en_m, dtype=float)[:2]
    R = float(radius_m)
    if R <= 0.0:
        return np.zeros((0, 2))
    vp = p - c
    a = float(np.hypot(*vp))
    if a <= _EPS_M:
        half = np.pi if reach_m >= R else 0.0
        phi0 = 0.0
    else:
        # |x - p|^2 = a^2 + R^2 - 2 a R cos(phi) <= reach^2 on the arc |phi| <= half
        cos_half = (a * a + R * R - reach_m * reach_m) / (2.0 * a * R)
        if cos_half > 1.0:
            return np.zeros((0, 2))
        half = float(np.arccos(max(cos_half, -1.0)))
        phi0 = float(np.arctan2(vp[1], vp[0]))
    n = max(int(np.ceil(2.0 * half * R / spacing_m)) + 1, 2)
    phi = phi0 + np.linspace(-half, half, n)
    return c + R * np.column_stack((np.cos(phi), np.sin(phi)))


ARC_STEP_M = 0.5
"""Spacing of the samples of the range's circle in :class:`Zone`'s joint bound (m): the bound
is lowered by half of it, so it stays a bound however coarse the samples."""
ARC_SAMPLES_MAX = 1 << 15


@dataclass(frozen=True, slots=True, eq=False)
class Zone:
    """The keep-out zone swept over one or more predicted tracks: the union of capsules, one
    per leg ``a_i -> b_i`` of each track's sweep (:class:`~.track.Track`), of radius
    ``radius_i`` -- the keep-out radius plus the larger spread of the leg's two ends and
    the inflation for the estimate's uncertainty.  Horizontal (E, N) metres.

    The union of the discs centred anywhere on a leg is exactly its capsule, so no place
    between two predicted points is missed however far apart they are.  ``keepout_m`` is
    the clearance asked of the UGV (the radius and its margin, none of the uncertainty):
    the UAV may be anywhere in the **disc region** ``A``, the capsules of radius
    ``radius_i - keepout_m``.

    ``range_floor``: ``(p, rho)``, the range's evidence (:func:`range_floor_m`): over the
    zone's time the UAV stays at least ``rho`` from ``p`` (the UGV's reported position),
    whatever its estimate says.  The UAV is then in ``U = A minus the open disc B(p, rho)``,
    and a point ``x`` is clear by ``dist(x, U) - keepout_m`` (:meth:`clearance`)."""

    a_en_m: np.ndarray  # (S, 2)
    b_en_m: np.ndarray  # (S, 2)
    radius_m: np.ndarray  # (S,)
    range_floor: tuple[np.ndarray, float] | None = None
    keepout_m: float = 0.0
    _arc: tuple | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        if self.range_floor is not None and not self.empty:
            object.__setattr__(self, "_arc", self._arc_inside())

    @classmethod
    def swept(
        cls,
        tracks: Sequence,
        radius_m: float,
        inflation_m: Sequence[float] | float = 0.0,
        range_floor: tuple[np.ndarray, float] | None = None,
        keepout_m: float | None = None,
    ) -> Zone:
        """The zone of radius ``radius_m`` swept over ``tracks``, each inflated by its own
        ``inflation_m`` (one value for all, or one per track); ``keepout_m`` the clearance
        asked (default ``radius_m``)."""
        keep = float(radius_m if keepout_m is None else keepout_m)
        infl = np.broadcast_to(np.asarray(inflation_m, dtype=float), (len(tracks),))
        A, B, R = [], [], []
        for tr, k in zip(tracks, infl, strict=True):
            P = np.asarray(tr.sweep_enu_m, dtype=float)[:, :2]
            sp = np.asarray(tr.sweep_spread_m, dtype=float)
            if len(P) == 1:
                P, sp = np.vstack((P, P)), np.concatenate((sp, sp))
            A.append(P[:-1])
            B.append(P[1:])
            R.append(radius_m + k + np.maximum(sp[:-1], sp[1:]))
        if not A:
            return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), range_floor, keep)
        return cls(np.vstack(A), np.vstack(B), np.concatenate(R), range_floor, keep)

    @property
    def empty(self) -> bool:
        return self.radius_m.size == 0

    def _legs(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each point's offset from each leg's foot of the perpendicular, east and north
        ``(M, S)`` each, and its length ``(M, S)``."""
        a, ab = self.a_en_m, self.b_en_m - self.a_en_m
        L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), _EPS_M)
        # worked in place: each leg's foot and the offset from it, in the dot product's order
        abx, aby = ab[:, 0], ab[:, 1]
        dx = P[:, 0, None] - a[None, :, 0]
        dy = P[:, 1, None] - a[None, :, 1]
        f = dx * abx
        f += dy * aby
        f /= L2
        np.clip(f, 0.0, 1.0, out=f)
        dx -= f * abx
        dy -= f * aby
        return dx, dy, np.hypot(dx, dy)

    def _arc_inside(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The samples of the range's circle ``|y - p| = rho`` that lie within half their
        spacing ``eta`` of the disc region ``A``: their angles (sorted), points ``(K, 2)``
        and ``eta``.  Every point of the circle in ``A`` is within ``eta`` of one of them."""
        p, rho = self.range_floor
        if not rho > 0.0:
            return np.zeros(0), np.zeros((0, 2)), 0.0
        n = int(np.clip(np.ceil(2.0 * np.pi * rho / ARC_STEP_M), 64, ARC_SAMPLES_MAX))
        th = -np.pi + 2.0 * np.pi * np.arange(n) / n
        S = np.asarray(p, dtype=float)[:2] + rho * np.column_stack((np.cos(th), np.sin(th)))
        eta = np.pi * rho / n  # half the arc between neighbours: more than half the chord
        *_, d = self._legs(S)
        near = np.min(d - self.uav_radius_m, axis=1) <= eta
        return th[near], S[near], eta

    @property
    def uav_radius_m(self) -> np.ndarray:
        """Each leg's capsule of the disc region ``A`` (where the UAV may be): ``(S,)``."""
        return np.maximum(self.radius_m - self.keepout_m, 0.0)

    def clearance(self, points_en_m: np.ndarray) -> np.ndarray:
        """How far each point ``(M, 2+)`` is outside the zone (m; negative inside, +inf
        for an empty zone): the best of three lower bounds of ``dist(x, U) - keepout_m``
        (class docstring) --

        * the discs alone: ``min_i (dist(x, leg_i) - radius_i)`` (inside ``A``, how deep);
        * the range alone: ``rho - |x - p| - keepout_m``;
        * both (:meth:`_joint`): the distance to ``A``'s part outside ``B(p, rho)``, which
          grows as the UGV steps away from where the discs say the UAV is even when every
          step brings it nearer the range's circle."""
        P = np.atleast_2d(np.asarray(points_en_m, dtype=float))[:, :2]
        if self.empty:
            return np.full(len(P), np.inf)
        dx, dy, d = self._legs(P)
        out = (d - self.radius_m).min(axis=1)
        if self.range_floor is None:
            return out
        p, rho = self.range_floor
        to_p = P - np.asarray(p, dtype=float)[:2]
        r = np.hypot(to_p[:, 0], to_p[:, 1])
        out = np.maximum(out, rho - r - self.keepout_m)
        return np.maximum(out, self._joint(to_p, r, dx, dy, d) - self.keepout_m)

    def _joint(self, to_p, r, dx, dy, d) -> np.ndarray:
        """A lower bound of ``dist(x, U)`` for points strictly inside ``B(p, rho)`` (``-inf``
        elsewhere, and where ``U`` is empty: the discs and the range disagree, and the
        bounds alone stand).

        For ``x`` inside ``B`` the point of ``U_i = capsule_i minus B`` nearest ``x`` is
        either the point of the capsule nearest ``x`` (when that lies outside ``B``: a
        nearest point inside ``B``'s complement is a local, so the global, minimum over the
        convex capsule) or on the circle ``|y - p| = rho`` within the capsule.  On the
        circle the distance grows with the angle from ``x``'s bearing, so the samples of
        :meth:`_arc_inside` nearest that bearing either way give it less ``eta``."""
        p, rho = self.range_floor
        th, S, eta = self._arc
        inside = r < rho
        out = np.full(len(r), np.inf)
        # the capsules' nearest points, where they lie outside B
        ru = self.uav_radius_m
        gap = d - ru
        with np.errstate(invalid="ignore", divide="ignore"):
            shrink = np.where(d > 0, gap / d, 0.0)
        qx = to_p[:, 0, None] - dx * shrink  # the nearest point, from p
        qy = to_p[:, 1, None] - dy * shrink
        ok = (gap > 0) & (np.hypot(qx, qy) >= rho)
        if ok.any():
            out = np.minimum(out, np.where(ok, gap, np.inf).min(axis=1))
        if len(th):
            bearing = np.arctan2(to_p[:, 1], to_p[:, 0])
            k = np.searchsorted(th, bearing)
            cand = np.stack((k % len(th), (k - 1) % len(th)))  # the next either way
            off = S[cand] - (to_p + np.asarray(p, dtype=float)[:2])[None]
            out = np.minimum(out, np.hypot(off[..., 0], off[..., 1]).min(axis=0) - eta)
        return np.where(inside & np.isfinite(out), out, -np.inf)


def range_floor_m(
    range_m: float,
    sigma_range_m: float,
    dz_max_m: float,
    reach_m: float,
    k_sigma: float = 3.0,
) -> float | None:
    """The range's evidence (:class:`Zone`'s ``range_floor`` figure): the UAV's least
    horizontal distance from the UGV over the zone's time, or None.

    A range ``r`` (to the UGV's real antenna) with the UAV at most ``dz_max`` above it puts
    the UAV at least ``h = sqrt((r - k sigma)^2 - dz_max^2)`` away horizontally, whatever its
    estimate says; moving by at most ``reach`` over the zone's time it stays at least
    ``h - reach`` away.  The UGV moving by ``x - p`` (its real position moves as its
    reported one: it steers on its estimate), the UAV is at least ``h - reach - |x - p|``
    from ``x``."""
    r = float(range_m) - k_sigma * float(sigma_range_m)
    if not (np.isfinite(r) and np.isfinite(dz_max_m)) or r <= max(dz_max_m, 0.0):
        return None
    h = float(np.sqrt(r * r - max(dz_max_m, 0.0) ** 2))
    return h - float(reach_m)
