"""``feasible``: our planner.  The objective is evaluated only where the UGV can really be.

Candidates: a lattice (``feasible_step_m``) over the disc of radius ``reach = reach_epochs * d``
around the UGV, the keep-out circle's arc within that reach (optima of a zone-limited
problem often lie on its boundary) and the UGV's own position.  A candidate survives if it
is outside the keep-out zone, inside the geofence and its shortest path around the zone
(:func:`.keepout.path_length_around`) is at most ``reach``.  Unlike the paper's regional
grid, whose cells all lie inside its 70 m zone, every surviving candidate can be reached.

Horizon: given the geometry matrices of the next epochs (from predicted satellite
positions; the caller builds them), a candidate's score is the mean of its objective over
the current and the future geometries, so that a place that stays good as the satellites
move beats one that is good only now.  The UAV is taken to stay where it is.

The UGV then steps toward the best candidate along the first leg of the shortest path
around the zone (:func:`.keepout.heading_around`); the step rules of :mod:`.motion` apply.
Commitment: given the previous step's target (still legal and within reach), the UGV keeps
it unless the best candidate improves on it by more than ``feasible_commit`` of the best's
gain over staying -- two near-equal optima (either way round the circle) would otherwise
take turns and the UGV would dither between them.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from coopnav_mav.core.planner import geofence, keepout
from coopnav_mav.core.planner.config import PlannerConfig
from coopnav_mav.core.planner.motion import TOL_M


@lru_cache(maxsize=16)
def lattice_offsets(reach_m: float, step_m: float) -> np.ndarray:
    """``(M, 2)`` lattice offsets within the disc of radius ``reach_m``; read-only."""
    n = int(np.floor(reach_m / step_m))
    ax = np.arange(-n, n + 1) * step_m
    e, nn = np.meshgrid(ax, ax, indexing="xy")
    off = np.column_stack((e.ravel(), nn.ravel()))
    off = off[np.hypot(off[:, 0], off[:, 1]) <= reach_m + TOL_M]
    off.setflags(write=False)
    return off


def reachable(
    cfg: PlannerConfig, pos_uav_enu_m: np.ndarray, pos_ugv_enu_m: np.ndarray, pts_en_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which points ``(M, 2)`` are legal (outside the zone, inside the fence) and within
    ``reach`` along the shortest path around the zone; and those path lengths."""
    p = np.asarray(pos_ugv_enu_m, dtype=float)
    c = np.asarray(pos_uav_enu_m, dtype=float)[:2]
    R = cfg.keepout_radius_m
    keep = keepout.outside_keepout(pts_en_m, c, R) >= -TOL_M
    if cfg.geofence_enu_m is not None:
        keep &= geofence.inside_polygon(pts_en_m, cfg.geofence_enu_m)
    length = np.full(len(pts_en_m), np.inf)
    length[keep] = keepout.path_length_around(p, pts_en_m[keep], c, R)
    return length <= cfg.reach_epochs * cfg.d_m + TOL_M, length


def feasible_candidates(
    cfg: PlannerConfig, pos_uav_enu_m: np.ndarray, pos_ugv_enu_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Reachable, legal candidates ``(M, 3)`` at ground height and their path lengths."""
    p = np.asarray(pos_ugv_enu_m, dtype=float)
    c = np.asarray(pos_uav_enu_m, dtype=float)[:2]
    reach = cfg.reach_epochs * cfg.d_m
    pts = np.vstack(
        (
            p[None, :2],
            p[:2] + lattice_offsets(float(reach), float(cfg.feasible_step_m)),
            keepout.arc_points_within(p, c, cfg.keepout_radius_m, reach, cfg.feasible_step_m),
        )
    )
    ok, length = reachable(cfg, pos_uav_enu_m, p, pts)
    pts, length = pts[ok], length[ok]
    cands = np.empty((pts.shape[0], 3))
    cands[:, :2] = pts
    cands[:, 2] = p[2]
    return cands, length
