"""Planner benchmark cases: one planning step per call, as the companion runs it each epoch.

* ``planner_regional_step``: the paper's regional strategy, 50 m x 50 m grid at 1 m
  (2601 cells) evaluated in one batched Sherman-Morrison call.
* ``planner_regional_step_naive``: the same step with one ``np.linalg.inv`` per cell (the
  baseline the batched form replaces), run beside it.
* ``planner_feasible_step``: ``feasible``'s plan alone (``plan_step``: its 60 s horizon, a
  reach of 60 m on a 3 m grid, ~1000 places with their paths and the horizon's
  information), given what the companion gives it: the filter's position covariance, the
  anchor's accuracy and the previous range's anchor.
* ``planner_step``, ``planner_step_two_ugvs``: the companion's whole planning half of one
  epoch (:meth:`coopnav_mav.core.planning.Planning.plan`: the UAV's predicted track, the
  keep-out zones of every live hypothesis, the plan -- two UGVs jointly --, the safety
  rule), replayed on the epochs 20-80 s of a seeded building run (``building``,
  ``building-two-ugvs``, seed 0); each timed call plans every one of those epochs and
  returns the per-epoch median and 99th percentile (ms): the goal is the p99.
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
    return lambda: plan_step(cfg, G, UAV, UGV, P_POS, 0.05, ANCHOR_COV, UGV)


FROM_S, TO_S = 20.0, 80.0


def _epochs(scenario: str) -> tuple:
    """The companion's planning inputs at each epoch from ``FROM_S`` to ``TO_S`` of a seeded
    run of ``scenario`` (its books copied as they stood: a plan changes them)."""
    import copy

    from coopnav_mav.core.feed import CompanionFeed, drive
    from coopnav_mav.core.types import UgvGoto, UgvHold
    from coopnav_tools.table import companion_config
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import World

    sc = load_scenario(scenario, seed=0, duration_s=TO_S)
    feed = CompanionFeed(companion_config(sc, "feasible"), record=False)
    world = World(sc, 0)
    planning = feed.companion.planning
    plan, seen = planning.plan, []

    def keep(end, s, frame, books, G):
        # the inputs as they stood before this epoch's plan, then the plan itself
        if end.t_gps_s - sc.t_start_gps_s >= FROM_S:
            seen.append((end, s, frame, copy.deepcopy(books), G))
        return plan(end, s, frame, books, G)

    planning.plan = keep  # this companion's instance only
    for ep in drive(feed, (world.step() for _ in range(world.n_ticks))):
        for o in ep.outputs:
            if isinstance(o, UgvGoto | UgvHold):
                world.command(o)
    del planning.plan
    return planning, tuple(seen)


def _step_setup(scenario: str):
    import copy
    import time

    planning, eps = _epochs(scenario)

    def run() -> dict:
        ms = []
        for end, s, frame, books, G in eps:
            b = copy.deepcopy(books)
            t0 = time.perf_counter()
            planning.plan(end, s, frame, b, G)
            ms.append((time.perf_counter() - t0) * 1e3)
        return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
                "epochs": len(ms)}  # fmt: skip

    return run


CASES = {
    "planner_regional_step": _regional_setup,
    "planner_regional_step_naive": _regional_naive_setup,
    "planner_feasible_step": _feasible_setup,
    "planner_step": lambda: _step_setup("building"),
    "planner_step_two_ugvs": lambda: _step_setup("building-two-ugvs"),
}
REPEATS = {"planner_regional_step_naive": 5, "planner_step": 3, "planner_step_two_ugvs": 3}
