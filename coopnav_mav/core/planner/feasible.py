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
5. **Worth moving.**  The UGV stays (row 0) unless the chosen place beats staying by more
   than ``feasible_min_gain`` of staying's value (0 by default: any gain).

The UGV then steps ``d_m`` along the chosen path; only that step is sent (the plan is made
again next epoch).  Vectorised: the places, the paths and the scores are arrays, with one
array step per hop of a path and per sample of the horizon.
"""

from __future__ import annotations

import numpy as np

from coopnav_mav.core.planner import geofence, information, keepout, obstacles, reach, track
from coopnav_mav.core.planner.config import PlannerConfig
from coopnav_mav.core.planner.objective import Objective, gnss_ridge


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
    vals = _values(cfg, obj, uav_at, plans, dt, P_ss_enu_m2, anchor_cov_enu_m2, ugv)
    cands = np.empty((len(R.cells_en_m), 3))
    cands[:, :2] = R.cells_en_m
    cands[:, 2] = ugv[2]
    best = _best(vals)
    if best is not None and prev_target_enu_m is not None:
        d = np.hypot(*(R.cells_en_m - np.asarray(prev_target_enu_m, dtype=float)[:2]).T)
        kept = int(np.argmin(d))
        if d[kept] <= 0.75 * cfg.feasible_step_m:  # the previous target is still reachable
            best = committed(vals, best, kept, cfg.feasible_commit, float(vals[0]))
    if best is not None:
        best = worth_moving(vals, best, 0, cfg.feasible_min_gain)
    return cands, vals, best, plans, R


def _values(cfg, obj: Objective, uav_at, plans, dt, P_ss, anchor_cov, ugv) -> np.ndarray:
    if obj.kind == "filter":
        P_ss = obj.P_pos_enu_m2 if P_ss is None else P_ss
        A = np.zeros((3, 3)) if anchor_cov is None else anchor_cov
        return information.horizon_trace(
            obj.Z0, uav_at, plans, dt, P_ss, cfg.uav_error_tau_s, A, cfg.anchor_error_tau_s,
            obj.sigma_range_m, cfg.ranges_per_s, cfg.max_range_m, ugv,
            gnss_ridge(obj.G, cfg.sigma_ure_m),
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


def worth_moving(vals: np.ndarray, best: int, stay: int, min_gain: float) -> int:
    """``best`` when it beats staying (index ``stay``) by more than ``min_gain`` of
    staying's value, else ``stay``."""
    v0 = float(vals[stay])
    if not np.isfinite(v0) or v0 - float(vals[best]) > min_gain * abs(v0):
        return best
    return stay


PAIR_CANDIDATES = 40
"""Two UGVs: each one's best places alone (and staying, and its kept target) are paired,
``PAIR_CANDIDATES`` each: the pairs are scored together (their lines of sight share the
UAV's error, so the best pair is not the two best places alone)."""
MIN_SEPARATION_M = 5.0
"""Two UGVs' plans never bring them closer than this at any sample of the horizon."""


def plan_pair(
    cfg: PlannerConfig,
    objs: list[Objective],
    Z0_joint: np.ndarray,
    pos_uav_enu_m: np.ndarray,
    ugvs: list[np.ndarray],
    *,
    uav_track: track.Track | None = None,
    zones: list[keepout.Zone | None] | None = None,
    headings: list[float | None] | None = None,
    prev_targets: list[np.ndarray | None] | None = None,
    P_ss_enu_m2: np.ndarray | None = None,
    anchor_covs: list[np.ndarray | None] | None = None,
):
    """Two UGVs planned jointly (:data:`PAIR_CANDIDATES`): per UGV ``(cands, values alone,
    best index or None, plans, reach)`` with ``best`` the pair's choice; the pair's value."""
    n = len(ugvs)
    zones = zones or [None] * n
    headings = headings or [None] * n
    prev_targets = prev_targets or [None] * n
    anchor_covs = [np.zeros((3, 3)) if a is None else a for a in (anchor_covs or [None] * n)]
    alone = [
        plan(cfg, objs[i], pos_uav_enu_m, ugvs[i], uav_track=uav_track, zone=zones[i],
             heading_rad=headings[i], prev_target_enu_m=prev_targets[i],
             P_ss_enu_m2=P_ss_enu_m2, anchor_cov_enu_m2=anchor_covs[i])
        for i in range(n)
    ]  # fmt: skip
    picks = [_picks(cfg, a, prev_targets[i]) for i, a in enumerate(alone)]
    (c0, v0, b0, p0, r0), (c1, v1, b1, p1, r1) = alone
    i0, i1 = np.meshgrid(picks[0], picks[1], indexing="ij")
    i0, i1 = i0.ravel(), i1.ravel()
    pairs = np.stack((p0[i0], p1[i1]), axis=2)  # (K0 K1, J, 2, 3)
    times, dt = horizon_times(cfg)
    uav = np.asarray(pos_uav_enu_m, dtype=float)
    uav_at = uav_track.at(times) if uav_track is not None else np.repeat(uav[None], len(times), 0)
    P_ss = objs[0].P_pos_enu_m2 if P_ss_enu_m2 is None else P_ss_enu_m2
    vals = information.horizon_trace(
        Z0_joint, uav_at, pairs, dt, P_ss, cfg.uav_error_tau_s, np.stack(anchor_covs),
        cfg.anchor_error_tau_s, objs[0].sigma_range_m, cfg.ranges_per_s, cfg.max_range_m,
        ridge=gnss_ridge(objs[0].G, cfg.sigma_ure_m),
    )  # fmt: skip
    sep = np.min(np.linalg.norm(pairs[:, :, 0, :2] - pairs[:, :, 1, :2], axis=2), axis=1)
    vals = np.where(sep >= MIN_SEPARATION_M, vals, np.inf)
    best = _best(vals)
    if best is not None:
        kept = _kept_pair(cfg, alone, prev_targets, i0, i1)
        stay = np.flatnonzero((i0 == 0) & (i1 == 0))
        if kept is not None and stay.size:
            best = committed(vals, best, kept, cfg.feasible_commit, float(vals[stay[0]]))
        if stay.size:
            best = worth_moving(vals, best, int(stay[0]), cfg.feasible_min_gain)
    out = []
    for k, (c, v, _b, p, r) in enumerate(alone):
        idx = None if best is None else int((i0, i1)[k][best])
        out.append((c, v, idx, p, r))
    return out, (float(vals[best]) if best is not None else float("nan"))


def _picks(cfg: PlannerConfig, alone, prev_target) -> np.ndarray:
    """Indices of one UGV's places to pair: its best alone, staying (0), its kept target."""
    cands, vals = alone[0], alone[1]
    order = np.argsort(np.where(np.isfinite(vals), vals, np.inf))[:PAIR_CANDIDATES]
    extra = [0]
    if prev_target is not None:
        d = np.hypot(*(cands[:, :2] - np.asarray(prev_target, dtype=float)[:2]).T)
        if d.min() <= 0.75 * cfg.feasible_step_m:
            extra.append(int(np.argmin(d)))
    return np.unique(np.concatenate((order, extra)))


def _kept_pair(cfg, alone, prev_targets, i0, i1) -> int | None:
    kept = []
    for (cands, *_), t in zip(alone, prev_targets, strict=True):
        if t is None:
            return None
        d = np.hypot(*(cands[:, :2] - np.asarray(t, dtype=float)[:2]).T)
        if d.min() > 0.75 * cfg.feasible_step_m:
            return None
        kept.append(int(np.argmin(d)))
    hit = np.flatnonzero((i0 == kept[0]) & (i1 == kept[1]))
    return int(hit[0]) if hit.size else None
