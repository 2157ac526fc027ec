"""One constrained UGV move: at most ``d`` per step, out of the keep-out zone, inside the
geofence, clear of the obstacles.

The goal may be a desired next position or a far target.  The keep-out rule
(:mod:`.keepout`) gives the point nearest the goal within a step and outside the zone; if
that leaves the geofence (or, for a non-convex fence, the step cuts a corner outside it)
or meets an obstacle, the UGV takes, among a ring of reachable samples, the one that

1. keeps it inside the fence (or brings it closest to the fence if it is outside),
2. then violates the keep-out zone least (or leaves it fastest when already inside),
3. then lies nearest the goal.

The fence comes first because it stands for hard limits (a field's edge, water), the
keep-out zone for a GNSS-quality margin.  Holding still is always a sample, so a UGV that
starts in a legal place never leaves it.
"""

from __future__ import annotations

import numpy as np

from coopnav_mav.core.planner import geofence, keepout, obstacles
from coopnav_mav.core.planner.config import PlannerConfig

RING_FRACTIONS = (1.0, 0.75, 0.5, 0.25)
RING_HEADINGS = 72
TOL_M = 1e-9
"""Violations below this are float round-off (a point placed on the circle), not violations."""

_RING_UNIT = np.column_stack(
    (
        np.cos(np.arange(RING_HEADINGS) * 2 * np.pi / RING_HEADINGS),
        np.sin(np.arange(RING_HEADINGS) * 2 * np.pi / RING_HEADINGS),
    )
)


def fence_ok(cfg: PlannerConfig, pos_en_m: np.ndarray, points_en_m: np.ndarray) -> np.ndarray:
    """Points inside the fence whose straight move from ``pos`` stays inside (if ``pos`` is)
    and does not meet an obstacle."""
    pts = np.atleast_2d(points_en_m)
    ok = np.ones(len(pts), dtype=bool)
    poly = cfg.geofence_enu_m
    if poly is not None:
        ok &= geofence.inside_polygon(pts, poly)
        if geofence.inside_polygon(np.asarray(pos_en_m)[None, :2], poly)[0]:
            ok &= ~geofence.segments_cross_boundary(pos_en_m, pts, poly)
    if cfg.obstacles_enu_m:
        ok &= ~obstacles.crossed(pos_en_m, pts, cfg.obstacles_enu_m)
    return ok


def constrained_step(
    cfg: PlannerConfig,
    pos_ugv_en_m: np.ndarray,
    goal_en_m: np.ndarray,
    center_en_m: np.ndarray,
) -> tuple[np.ndarray, str]:
    """Next horizontal UGV position ``(2,)`` and why it is not the plain step toward the goal."""
    p = np.asarray(pos_ugv_en_m, dtype=float)[:2]
    c = np.asarray(center_en_m, dtype=float)[:2]
    q = np.asarray(goal_en_m, dtype=float)[:2]
    x, reason = keepout.resolve_keepout(p, q, c, cfg.keepout_radius_m, cfg.d_m)
    poly = cfg.geofence_enu_m
    if (poly is None and not cfg.obstacles_enu_m) or fence_ok(cfg, p, x[None, :])[0]:
        return x, reason
    rings = np.concatenate([p + f * cfg.d_m * _RING_UNIT for f in RING_FRACTIONS])
    along = p + np.linspace(0.0, 1.0, 9)[:, None] * (x - p)
    arc = keepout.arc_points_within(p, c, cfg.keepout_radius_m, cfg.d_m, cfg.d_m / 20.0)
    S = np.vstack((p[None, :], x[None, :], along, rings, arc))
    S = S[np.hypot(*(S - p).T) <= cfg.d_m * (1.0 + 1e-12)]
    ok = fence_ok(cfg, p, S)
    v_fence = np.where(
        ok, 0.0, 1.0 if poly is None else 1.0 + geofence.distance_to_boundary(S, poly)
    )
    v_keep = np.maximum(-keepout.outside_keepout(S, c, cfg.keepout_radius_m), 0.0)
    v_keep[v_keep < TOL_M] = 0.0
    dq = np.hypot(*(S - q).T)
    best = np.lexsort((dq, v_keep, v_fence))[0]
    why = "geofence: step limited" if ok[best] else "outside geofence: heading back"
    return S[best], why if not reason else f"{reason}; {why}"
