"""Planner benchmark cases: one planning step per call, as the companion runs it each epoch.

* ``planner_regional_step``: the paper's regional strategy, 50 m x 50 m grid at 1 m
  (2601 cells) evaluated in one batched Sherman-Morrison call.
* ``planner_regional_step_naive``: the same step with one ``np.linalg.inv`` per cell (the
  baseline the batched form replaces), run beside it.
* ``planner_feasible_step``: ``feasible`` with its default reach (60 steps of 1 m, 2 m
  lattice, ~2900 candidates) and its default objective ``filter``, given what the
  companion gives it: the filter's position covariance, the anchor's accuracy and the
  previous range's anchor (and three future geometries, one minute apart, which
  ``filter`` checks and does not use).
"""

from __future__ import annotations

import numpy as np

from coopnav_mav.core import dop, frames, masks
from coopnav_mav.core.orbits import NominalConstellation
from coopnav_mav.core.planner import PlannerConfig, plan_step
from coopnav_mav.core.planner.motion import constrained_step
from coopnav_mav.core.planner.regional import regional_candidates

T0_GPS_S = 2200 * 604800.0 + 300000.0
UAV = np.array([0.0, 0.0, 30.0])
UGV = np.array([80.0, 10.0, 0.0])


def _building_G(t_gps_s: float = T0_GPS_S) -> np.ndarray:
    """G of a UAV against a building at a fixed place/time (deterministic)."""
    rx = frames.lla2ecef(np.radians(39.63), np.radians(-79.95), 300.0)
    sats = NominalConstellation(("G",)).states(t_gps_s)
    az, el, _ = frames.azel(sats.pos_ecef_m, rx)
    vis = masks.preset("building").visible(az, el)
    return dop.geometry_matrix(frames.enu_from_azel(az[vis], el[vis]))


def _regional_setup():
    cfg, G = PlannerConfig(strategy="regional"), _building_G()
    return lambda: plan_step(cfg, G, UAV, UGV)


def naive_regional_step(cfg: PlannerConfig, G: np.ndarray, uav: np.ndarray, ugv: np.ndarray):
    """Baseline: the regional step with a per-cell inverse of the augmented normal matrix."""
    cands = regional_candidates(uav, ugv[2], cfg.grid_size_m, cfg.grid_step_m)
    rows = dop.uwb_rows(dop.uwb_unit_vectors(uav, cands), G.shape[1])
    vals = np.empty(len(cands))
    for i, row in enumerate(rows):
        Ga = np.vstack((G, row))
        vals[i] = np.sqrt(np.trace(np.linalg.inv(Ga.T @ Ga)[:3, :3]))
    target = cands[int(np.argmin(vals))]
    return constrained_step(cfg, ugv[:2], target[:2], uav[:2])


def _regional_naive_setup():
    cfg, G = PlannerConfig(strategy="regional"), _building_G()
    return lambda: naive_regional_step(cfg, G, UAV, UGV)


P_POS = np.array([[7.8, 6.7, -9.6], [6.7, 33.9, 21.8], [-9.6, 21.8, 68.9]])
"""A filter covariance of the building scenario (seed 0, 10 s in), ENU m^2."""
ANCHOR_COV = np.diag([0.66, 0.66, 1.3])


def _feasible_setup():
    cfg, G = PlannerConfig(strategy="feasible"), _building_G()
    future = [_building_G(T0_GPS_S + 60.0 * k) for k in (1, 2, 3)]
    return lambda: plan_step(cfg, G, UAV, UGV, P_POS, 0.05, future, ANCHOR_COV, UGV)


CASES = {
    "planner_regional_step": _regional_setup,
    "planner_regional_step_naive": _regional_naive_setup,
    "planner_feasible_step": _feasible_setup,
}
REPEATS = {"planner_regional_step_naive": 5}
