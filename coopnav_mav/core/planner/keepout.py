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

Also here: the shortest path around the circle (the ``feasible`` planner's reach).
"""

from __future__ import annotations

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


def path_length_around(
    pos_ugv_en_m: np.ndarray, points_en_m: np.ndarray, center_en_m: np.ndarray, radius_m: float
) -> np.ndarray:
    """Length of the shortest path from ``p`` to each point ``(M, 2)`` that avoids the open disc.

    With ``a = |p - c|``, ``b = |x - c|`` (both >= R), the angle ``theta`` between them and
    the tangent angles ``alpha_p = acos(R / a)``, ``alpha_x = acos(R / b)``: if
    ``theta <= alpha_p + alpha_x`` the straight segment clears the disc and the length is
    ``|x - p|``; else it is tangent + arc + tangent,
    ``sqrt(a^2 - R^2) + sqrt(b^2 - R^2) + R (theta - alpha_p - alpha_x)``.
    From inside the disc (the UGV must leave anyway) the straight distance is used."""
    p = np.asarray(pos_ugv_en_m, dtype=float)[:2]
    c = np.asarray(center_en_m, dtype=float)[:2]
    X = np.atleast_2d(np.asarray(points_en_m, dtype=float))[:, :2]
    R = float(radius_m)
    straight = np.hypot(X[:, 0] - p[0], X[:, 1] - p[1])
    vp = p - c
    a = float(np.hypot(*vp))
    if R <= 0.0 or a < R:
        return straight
    vx = X - c
    b = np.maximum(np.hypot(vx[:, 0], vx[:, 1]), R)
    cos_t = (vx @ vp) / np.maximum(a * b, _EPS_M)
    theta = np.arccos(np.clip(cos_t, -1.0, 1.0))
    ap = np.arccos(min(R / a, 1.0))
    ax = np.arccos(np.clip(R / b, -1.0, 1.0))
    wrap = np.sqrt(a * a - R * R) + np.sqrt(b * b - R * R) + R * (theta - ap - ax)
    return np.where(theta <= ap + ax, straight, wrap)


def heading_around(
    pos_ugv_en_m: np.ndarray, target_en_m: np.ndarray, center_en_m: np.ndarray, radius_m: float
) -> np.ndarray:
    """Unit direction of the first leg of the shortest path to ``target`` around the disc.

    Straight at the target when the segment clears the disc; otherwise toward the tangent
    point on the short side (along the circle's tangent when the UGV is on the circle)."""
    p = np.asarray(pos_ugv_en_m, dtype=float)[:2]
    t = np.asarray(target_en_m, dtype=float)[:2]
    c = np.asarray(center_en_m, dtype=float)[:2]
    R = float(radius_m)
    straight, _ = _unit(t - p)
    vp, vt = p - c, t - c
    a = float(np.hypot(*vp))
    if R <= 0.0 or a < R:
        return straight
    b = max(float(np.hypot(*vt)), R)
    theta = float(np.arccos(np.clip(vp @ vt / max(a * b, _EPS_M), -1.0, 1.0)))
    ap = float(np.arccos(min(R / a, 1.0)))
    ax = float(np.arccos(min(R / b, 1.0)))
    if theta <= ap + ax:
        return straight
    # Counter-clockwise (seen from above, E-N) when the target lies to the left of c->p.
    s = 1.0 if vp[0] * vt[1] - vp[1] * vt[0] >= 0.0 else -1.0
    e = vp / a
    rot = np.array([[np.cos(s * ap), -np.sin(s * ap)], [np.sin(s * ap), np.cos(s * ap)]])
    tangent_pt = c + R * (rot @ e)
    u, n = _unit(tangent_pt - p)
    if n > _EPS_M:
        return u
    return s * np.array([-e[1], e[0]])  # on the circle: along its tangent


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
