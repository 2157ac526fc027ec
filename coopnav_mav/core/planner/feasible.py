"""``feasible``: our planner, a receding-horizon plan of the UGV's path.

Every epoch:

1. **Where the UGV can be.**  The places it can drive to within the horizon
   (:func:`.reach.reachable`: a grid of ``feasible_step_m`` around it, each place's
   shortest path over free ground): free is outside the keep-out zone swept over the UAV's
   predicted track (:class:`.keepout.Zone`; without a track, the circle of the radius in
   force round the UAV's estimate), clear of the obstacles by their margin and inside the
   geofence.  So every path it considers stays legal for the whole horizon, wherever the
   UAV is predicted to fly meanwhile.
2. **When.**  Along each path the UGV drives at its speed and turns at its turn rate
   (:func:`.reach.positions_at`): its place at each sample of the horizon.
3. **What it is worth.**  The UAV's expected position variance over the horizon with the
   ranges from those places to the UAV's predicted places (:func:`.information.
   horizon_trace`, for the ``filter`` objective: the filter's covariance, the anchor's own
   error, the lines of sight already used, the errors' correlation times); other objectives
   are averaged over the horizon's samples.
4. **Commitment.**  Given the previous epoch's target (still reachable), the UGV keeps it
   unless the best place improves on it by more than ``feasible_commit`` of the best's gain
   over staying -- two near-equal optima would otherwise take turns.

The UGV then steps ``d_m`` along the chosen path; only that step is sent (the plan is made
again next epoch).  Vectorised: the places, the paths and the scores are arrays, with one
array step per hop of a path and per sample of the horizon.
"""

from __future__ import annotations

import numpy as np

from coopnav_mav.core.planner import geofence, information, keepout, obstacles, reach, track
from coopnav_mav.core.planner.config import PlannerConfig
from coopnav_mav.core.planner.objective import Objective


def free_test(cfg: PlannerConfig, pos_uav_enu_m: np.ndarray, zone: keepout.Zone | None):
    """``free(points (N, 2)) -> (N,) bool``: outside the zone (or the circle of
    ``cfg.keepout_radius_m`` round the UAV), clear of the obstacles, inside the fence."""
    c = np.asarray(pos_uav_enu_m, dtype=float)[:2]

    def free(P: np.ndarray) -> np.ndarray:
        if zone is not None:
            ok = zone.clearance(P) >= 0.0
        else:
            ok = keepout.outside_keepout(P, c, cfg.keepout_radius_m) >= 0.0
        if cfg.obstacles_enu_m:
            ok &= obstacles.clear(P, cfg.obstacles_enu_m, cfg.obstacle_margin_m)
        if cfg.geofence_enu_m is not None:
            ok &= geofence.inside_polygon(P, cfg.geofence_enu_m)
        return ok

    return free


def horizon_times(cfg: PlannerConfig) -> tuple[np.ndarray, np.ndarray]:
    """The horizon's samples after now ``(J,)`` (s) and the interval each closes ``(J,)``."""
    t = track.sample_times(cfg.horizon_s, cfg.horizon_step_s)
    return t[1:], np.diff(t)


def plan(
    cfg: PlannerConfig,
    obj: Objective,
    pos_uav_enu_m: np.ndarray,
    pos_ugv_enu_m: np.ndarray,
    *,
    uav_track: track.Track | None = None,
    zone: keepout.Zone | None = None,
    heading_rad: float | None = None,
    prev_target_enu_m: np.ndarray | None = None,
    P_ss_enu_m2: np.ndarray | None = None,
    anchor_cov_enu_m2: np.ndarray | None = None,
):
    """One epoch of the receding-horizon plan (module docstring).

    Returns ``(cands (M, 3), values (M,), best index or None, plans (M, J, 3), reach)``;
    row 0 of ``cands`` is staying where the UGV is."""
    uav = np.asarray(pos_uav_enu_m, dtype=float)
    ugv = np.asarray(pos_ugv_enu_m, dtype=float)
    R = reach.reachable(ugv[:2], free_test(cfg, uav, zone), cfg.reach_m, cfg.feasible_step_m)
    times, dt = horizon_times(cfg)
    turn = np.radians(cfg.max_turn_rate_dps)
    at = reach.positions_at(R, times, cfg.speed_mps, turn, heading_rad)  # (M, J, 2)
    plans = np.empty(at.shape[:2] + (3,))
    plans[..., :2] = at
    plans[..., 2] = ugv[2]
    uav_at = uav_track.at(times) if uav_track is not None else np.repeat(uav[None], len(times), 0)
    vals = _values(cfg, obj, uav_at, plans, dt, P_ss_enu_m2, anchor_cov_enu_m2)
    cands = np.empty((len(R.cells_en_m), 3))
    cands[:, :2] = R.cells_en_m
    cands[:, 2] = ugv[2]
    best = _best(vals)
    if best is not None and prev_target_enu_m is not None:
        d = np.hypot(*(R.cells_en_m - np.asarray(prev_target_enu_m, dtype=float)[:2]).T)
        kept = int(np.argmin(d))
        if d[kept] <= 0.75 * cfg.feasible_step_m:  # the previous target is still reachable
            best = committed(vals, best, kept, cfg.feasible_commit, float(vals[0]))
    return cands, vals, best, plans, R


def _values(cfg, obj: Objective, uav_at, plans, dt, P_ss, anchor_cov) -> np.ndarray:
    if obj.kind == "filter":
        P_ss = obj.P_pos_enu_m2 if P_ss is None else P_ss
        A = np.zeros((3, 3)) if anchor_cov is None else anchor_cov
        return information.horizon_trace(
            obj.Z0, uav_at, plans, dt, P_ss, cfg.uav_error_tau_s, A, cfg.anchor_error_tau_s,
            obj.sigma_range_m, cfg.ranges_per_s, cfg.max_range_m,
        )  # fmt: skip
    acc = np.zeros(plans.shape[0])
    for j in range(plans.shape[1]):  # the horizon's samples, each vectorised over the plans
        acc = acc + dt[j] * obj.evaluate(uav_at[j], plans[:, j])
    return acc / float(dt.sum())


def _best(vals: np.ndarray) -> int | None:
    if vals.size == 0 or not np.any(np.isfinite(vals)):
        return None
    return int(np.argmin(np.where(np.isfinite(vals), vals, np.inf)))


def committed(vals: np.ndarray, best: int, kept: int, commit: float, stay: float) -> int:
    """The kept target's index unless the best beats it by more than ``commit`` of the
    best's gain over staying (``stay``: the value of staying where the UGV is)."""
    if not np.isfinite(vals[kept]):
        return best
    gain = max(stay - float(vals[best]), 0.0) if np.isfinite(stay) else 0.0
    return kept if vals[kept] - vals[best] <= commit * gain else best
