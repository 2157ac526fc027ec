"""``plan_step``: one planning step of the cooperative UGV (called every GNSS epoch).

Inputs are the UAV's geometry matrix (``dop.geometry_matrix`` of the satellites it tracks,
ENU position columns), the UAV's best-known position and the UGV's position in one local
ENU frame; the UGV's up coordinate is the ground.  The strategy chooses a target and a goal
(the target itself or the first leg toward it); :mod:`.motion` enforces the step length,
the keep-out circle and the geofence (``feasible`` given a keep-out zone: the step and the
geofence; it plans outside that zone, and the companion's safety rule keeps to it).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from coopnav_mav.core.planner import feasible, greedy, information, regional
from coopnav_mav.core.planner.config import PlannerConfig, PlanResult
from coopnav_mav.core.planner.keepout import Zone
from coopnav_mav.core.planner.motion import constrained_step
from coopnav_mav.core.planner.objective import gnss_cov, make_objective
from coopnav_mav.core.planner.reach import point_along
from coopnav_mav.core.planner.track import Track


def _pos3(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"planner: {name} must be 3 finite ENU metres (got {v!r})")
    return a


def _prev_los(uav: np.ndarray, prev_anchor_enu_m) -> tuple | None:
    """The recent ranges' lines of sight ``(u (K, 3), rho (K,))`` from where the UGV stood."""
    if prev_anchor_enu_m is None:
        return None
    A = np.asarray(prev_anchor_enu_m, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(A)):
        raise ValueError("planner: prev_anchor_enu_m must be finite ENU metres")
    d = uav - A
    rho = np.linalg.norm(d, axis=1)
    ok = rho > 0
    return (d[ok] / rho[ok, None], rho[ok]) if ok.any() else None


def _zone_only(cfg: PlannerConfig, zone: Zone | None) -> PlannerConfig:
    """``feasible``'s motion rules given its keep-out ``zone``: the fence and the obstacles,
    no circle (without a zone: the circle too).  It plans outside
    the keep-out zone it is given -- swept over the UAV's track, for every hypothesis, with
    the range's evidence -- and the companion's safety rule has the last word on
    that zone; the circle of the radius in force round the estimate knows no range, and
    pushing the UGV out of it as the estimate's sigma grows (three satellites) carried the
    UGV, and the UAV's error with it, 300 m outward."""
    return replace(cfg, keepout_radius_m=0.0) if zone is not None else cfg


def _argmin_finite(vals: np.ndarray) -> int | None:
    if vals.size == 0 or not np.any(np.isfinite(vals)):
        return None
    return int(np.argmin(np.where(np.isfinite(vals), vals, np.inf)))


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


def plan_step(
    cfg: PlannerConfig,
    G_uav: np.ndarray,
    pos_uav_enu_m,
    pos_ugv_enu_m,
    P_pos_enu_m2: np.ndarray | None = None,
    sigma_uwb_m: float | None = None,
    anchor_cov_enu_m2: np.ndarray | None = None,
    prev_anchor_enu_m=None,
    prev_target_enu_m=None,
    *,
    uav_track: Track | None = None,
    zone: Zone | None = None,
    heading_rad: float | None = None,
) -> PlanResult:
    """Choose the UGV's next position.

    ``P_pos_enu_m2``: the filter's ENU position covariance (``covariance``, ``filter``);
    ``sigma_uwb_m``: the range sigma (default: the paper's filter value, 5 cm);
    ``anchor_cov_enu_m2``: the UGV's reported position covariance, ENU (``filter``; None:
    exact); ``prev_anchor_enu_m``: where the UGV stood for the recent ranges the filter
    fused, ``(3,)`` or ``(K, 3)`` (``filter``: those lines of sight are already in ``P``;
    None: no recent range);
    ``prev_target_enu_m``: the previous step's target (``feasible``: kept unless clearly
    beaten, :mod:`.feasible`).  ``feasible`` only: ``uav_track`` the UAV's predicted track
    (:mod:`.track`; None: it stays where it is), ``zone`` the keep-out swept over it
    (:class:`.keepout.Zone`; None: the circle of ``cfg.keepout_radius_m`` round the UAV),
    ``heading_rad`` the UGV's heading (ENU, from east; None: unknown).
    Raises ValueError on malformed input (wrong shapes, non-finite positions)."""
    uav = _pos3("pos_uav_enu_m", pos_uav_enu_m)
    ugv = _pos3("pos_ugv_enu_m", pos_ugv_enu_m)
    prev_los = _prev_los(uav, prev_anchor_enu_m)
    obj = make_objective(cfg, G_uav, P_pos_enu_m2, sigma_uwb_m, anchor_cov_enu_m2, prev_los)
    p = ugv[:2]
    note = obj.note
    empty = np.zeros((0, 3))
    plan_enu = None

    if cfg.strategy == "greedy":
        cands = greedy.greedy_candidates(ugv, cfg.d_m, cfg.n_headings)
        vals = obj.evaluate(uav, cands)
        best = _argmin_finite(vals)
    elif cfg.strategy == "regional":
        cands = regional.regional_candidates(uav, ugv[2], cfg.grid_size_m, cfg.grid_step_m)
        vals = obj.evaluate(uav, cands)
        best = _argmin_finite(vals)
    elif cfg.strategy == "feasible":
        if prev_target_enu_m is not None:
            prev_target_enu_m = _pos3("prev_target_enu_m", prev_target_enu_m)
        P_ss = gnss_cov(obj.G, cfg.sigma_ure_m)
        cands, vals, best, plans, R = feasible.plan(
            cfg, obj, uav, ugv, uav_track=uav_track, zone=zone, heading_rad=heading_rad,
            prev_target_enu_m=prev_target_enu_m, P_ss_enu_m2=P_ss,
            anchor_cov_enu_m2=anchor_cov_enu_m2,
        )  # fmt: skip
    else:
        cands, vals, best = empty, np.zeros(0), None

    why = ""
    if best is None:
        target, nxt_en = ugv.copy(), p.copy()
        why_not = "no finite objective" if cands.shape[0] else "no reachable legal position"
        note = _join(note, f"{why_not}: holding")
    elif cfg.strategy == "feasible":
        # the path's first step is legal by construction; the fence's rules still apply (a
        # corner is not cut), the keep-out is the zone's (module docstring)
        target = cands[best].copy()
        nxt_en, why = constrained_step(_zone_only(cfg, zone), p, point_along(R.chain_en_m[best], cfg.d_m),
                                       uav[:2])  # fmt: skip
        plan_enu = plans[best]
    else:
        # greedy: the chosen candidate; regional: the target itself -- the step of at most
        # d toward it (Eq. 19-23, toward) is what the motion rules produce when nothing is
        # in the way, and with the keep-out zone in the way the UGV slides along it
        target = cands[best].copy()
        nxt_en, why = constrained_step(cfg, p, target[:2], uav[:2])
    nxt = np.array([nxt_en[0], nxt_en[1], ugv[2]])
    now_next = obj.evaluate(uav, np.vstack((ugv, nxt)))
    return PlanResult(
        next_pos_ugv_enu_m=nxt,
        target_enu_m=target,
        objective_value=float(vals[best]) if best is not None else float(now_next[0]),
        objective_next=float(now_next[1]),
        objective_now=float(now_next[0]),
        candidates_enu_m=cands,
        candidate_values=vals,
        strategy=cfg.strategy,
        objective=cfg.objective,
        reason=_join(note, why),
        plan_enu_m=plan_enu,
    )


def plan_steps(
    cfg: PlannerConfig,
    G_uav: np.ndarray,
    pos_uav_enu_m,
    pos_ugvs_enu_m,
    P_pos_enu_m2: np.ndarray | None = None,
    sigma_uwb_m: float | None = None,
    anchor_covs=None,
    prev_anchors=None,
    prev_targets=None,
    *,
    uav_track: Track | None = None,
    zones=None,
    headings=None,
) -> list[PlanResult]:
    """:func:`plan_step` for several UGVs at once (per-UGV arguments as lists, one entry a
    UGV).  ``feasible`` with two UGVs plans them jointly (:func:`.feasible.plan_pair`: the
    pair whose ranges together inform the UAV best, kept apart); otherwise each UGV plans
    on its own."""
    n = len(pos_ugvs_enu_m)
    anchor_covs = anchor_covs or [None] * n
    prev_anchors = prev_anchors or [None] * n
    prev_targets = prev_targets or [None] * n
    zones = zones or [None] * n
    headings = headings or [None] * n
    if cfg.strategy != "feasible" or n != 2:
        return [
            plan_step(cfg, G_uav, pos_uav_enu_m, pos_ugvs_enu_m[i], P_pos_enu_m2, sigma_uwb_m,
                      anchor_covs[i], prev_anchors[i], prev_targets[i], uav_track=uav_track,
                      zone=zones[i], heading_rad=headings[i])
            for i in range(n)
        ]  # fmt: skip
    uav = _pos3("pos_uav_enu_m", pos_uav_enu_m)
    ugvs = [_pos3("pos_ugv_enu_m", u) for u in pos_ugvs_enu_m]
    los = [_prev_los(uav, a) for a in prev_anchors]
    objs = [make_objective(cfg, G_uav, P_pos_enu_m2, sigma_uwb_m, anchor_covs[i], los[i])
            for i in range(n)]  # fmt: skip
    targets = [None if t is None else _pos3("prev_target_enu_m", t) for t in prev_targets]
    o = objs[0]
    if o.kind == "filter":
        Z0 = information.joint_prior_many(
            o.P_pos_enu_m2,
            [(anchor_covs[i], *(los[i] if los[i] is not None else (None, None))) for i in range(n)],
            o.sigma_range_m,
        )
    else:  # the pair's score needs the joint state: the filter objective's
        fo = make_objective(replace(cfg, objective="filter"), G_uav, P_pos_enu_m2, sigma_uwb_m)
        Z0, o = information.joint_prior_many(fo.P_pos_enu_m2, [(None, None, None)] * n,
                                             fo.sigma_range_m), fo  # fmt: skip
        objs = [replace(x, Z0=fo.Z0, sigma_range_m=fo.sigma_range_m, kind="filter")
                for x in objs]  # fmt: skip
    P_ss = gnss_cov(o.G, cfg.sigma_ure_m)
    per, _ = feasible.plan_pair(cfg, objs, Z0, uav, ugvs, uav_track=uav_track, zones=zones,
                                headings=headings, prev_targets=targets, P_ss_enu_m2=P_ss,
                                anchor_covs=anchor_covs)  # fmt: skip
    out = []
    for i, (cands, vals, best, plans, R) in enumerate(per):
        ugv = ugvs[i]
        if best is None:
            target, nxt_en, note = (
                ugv.copy(),
                ugv[:2].copy(),
                "no reachable legal position: holding",
            )
            plan_enu = None
        else:
            target, note = cands[best].copy(), ""
            nxt_en, why = constrained_step(_zone_only(cfg, zones[i]), ugv[:2],
                                           point_along(R.chain_en_m[best], cfg.d_m),
                                           uav[:2])  # fmt: skip
            note = _join(note, why)
            plan_enu = plans[best]
        nxt = np.array([nxt_en[0], nxt_en[1], ugv[2]])
        now_next = objs[i].evaluate(uav, np.vstack((ugv, nxt)))
        out.append(PlanResult(
            next_pos_ugv_enu_m=nxt, target_enu_m=target,
            objective_value=float(vals[best]) if best is not None else float(now_next[0]),
            objective_next=float(now_next[1]), objective_now=float(now_next[0]),
            candidates_enu_m=cands, candidate_values=vals, strategy=cfg.strategy,
            objective=cfg.objective, reason=_join(objs[i].note, note), plan_enu_m=plan_enu,
        ))  # fmt: skip
    return out
