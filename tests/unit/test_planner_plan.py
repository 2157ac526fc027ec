"""``plan_step`` as the companion calls it: configuration checks, malformed input, degenerate
skies, the ``none`` strategy, and the result's fields."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav_mav.core import dop, frames
from coopnav_mav.core.planner import PlannerConfig, make_objective, plan_step

UAV = np.array([0.0, 0.0, 30.0])


def _G(n: int = 6, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    az = rng.uniform(0, 2 * np.pi, n)
    el = rng.uniform(np.radians(20), np.radians(80), n)
    return dop.geometry_matrix(frames.enu_from_azel(az, el))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"strategy": "fastest"}, "unknown strategy"),
        ({"objective": "gdop"}, "unknown objective"),
        ({"d_m": 0.0}, "d_m"),
        ({"d_m": float("nan")}, "d_m"),
        ({"grid_size_m": -5.0}, "grid_size_m"),
        ({"grid_size_m": 2.0, "grid_step_m": 3.0}, "grid_step_m"),
        ({"keepout_radius_m": -1.0}, "keepout_radius_m"),
        ({"n_headings": 0}, "n_headings"),
        ({"n_headings": 2.5}, "n_headings"),
        ({"horizon_s": 0.0}, "horizon_s"),
        ({"horizon_s": 10.0, "horizon_step_s": 20.0}, "horizon_step_s"),
        ({"max_turn_rate_dps": -1.0}, "max_turn_rate_dps"),
        ({"obstacles_enu_m": [[[0, 0], [1, 1]]]}, "obstacles_enu_m"),
        ({"d_m": "1"}, "d_m"),
        ({"n_headings": "10"}, "n_headings"),
        ({"uwb_sigma_ratio": 0.0}, "uwb_sigma_ratio"),
        ({"geofence_enu_m": [[0, 0], [1, 1]]}, "geofence"),
        ({"geofence_enu_m": [[0, 0], [1, 0], [np.nan, 1]]}, "non-finite"),
    ],
)
def test_bad_configuration_is_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PlannerConfig(**kwargs)


def test_defaults_are_the_papers():
    cfg = PlannerConfig()
    assert (cfg.d_m, cfg.n_headings, cfg.grid_size_m, cfg.grid_step_m) == (1.0, 10, 50.0, 1.0)
    assert cfg.keepout_radius_m == 70.0
    assert (cfg.strategy, cfg.objective) == ("feasible", "filter")  # ours, by default
    assert PlannerConfig(strategy="regional").objective == "pdop"  # the paper's objective
    fenced = PlannerConfig(geofence_enu_m=[[0, 0], [1, 0], [0, 1]])
    assert fenced.geofence_enu_m.shape == (3, 2) and not fenced.geofence_enu_m.flags.writeable


def test_malformed_input_raises():
    cfg = PlannerConfig()
    with pytest.raises(ValueError, match="pos_uav_enu_m"):
        plan_step(cfg, _G(), [0.0, np.nan, 30.0], [80.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="pos_ugv_enu_m"):
        plan_step(cfg, _G(), UAV, [80.0, 0.0])
    with pytest.raises(ValueError, match="G must be"):
        plan_step(cfg, np.zeros((5, 3)), UAV, [80.0, 0.0, 0.0])
    G = _G()
    G[2, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        plan_step(cfg, G, UAV, [80.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="prev_target_enu_m"):
        plan_step(PlannerConfig(strategy="feasible"), _G(), UAV, [80.0, 0.0, 0.0],
                  prev_target_enu_m=[np.nan, 0.0, 0.0])  # fmt: skip


@pytest.mark.parametrize("strategy", ["greedy", "regional", "feasible"])
def test_result_fields_are_consistent(strategy):
    cfg = PlannerConfig(strategy=strategy, grid_step_m=2.0)
    ugv = np.array([75.0, -20.0, -1.0])
    r = plan_step(cfg, _G(), UAV, ugv)
    obj = make_objective(cfg, _G())
    # the paper's strategies keep the paper's PDOP; ours defaults to the filter's covariance
    assert r.strategy == strategy and r.objective == (
        "filter" if strategy == "feasible" else "pdop"
    )
    assert r.candidates_enu_m.shape == (r.candidate_values.size, 3)
    if strategy == "greedy":
        assert r.candidates_enu_m.shape == (10, 3)
    if strategy == "regional":
        assert r.candidates_enu_m.shape == (26 * 26, 3)
    if strategy == "feasible":  # its values are means over the horizon (test_planner_horizon)
        assert r.plan_enu_m.shape == (12, 3) and np.isfinite(r.candidate_values).all()
    else:
        np.testing.assert_allclose(r.candidate_values, obj.evaluate(UAV, r.candidates_enu_m))
    assert r.objective_value == pytest.approx(r.candidate_values.min())
    assert r.objective_now == pytest.approx(obj.evaluate(UAV, ugv[None, :])[0])
    nxt = obj.evaluate(UAV, r.next_pos_ugv_enu_m[None, :])[0]
    assert r.objective_next == pytest.approx(nxt)
    assert r.next_pos_ugv_enu_m[2] == -1.0 and r.target_enu_m[2] == -1.0


def test_the_planner_has_no_strategy_that_plans_nothing():
    """Not planning is the UGV's role (parked, absent), never a strategy."""
    with pytest.raises(ValueError, match="unknown strategy 'none'"):
        PlannerConfig(strategy="none")


def test_three_satellites_are_repaired_by_the_range_two_are_not():
    """With 3 satellites G^T G is singular but one range makes 4 observations of 4 unknowns;
    with 2 nothing is solvable: hold, and say so."""
    r3 = plan_step(PlannerConfig(strategy="greedy"), _G(3), UAV, [90.0, 0.0, 0.0])
    assert np.isfinite(r3.objective_value) and np.linalg.norm(r3.next_pos_ugv_enu_m[:2]) > 0
    assert np.isinf(dop.dops(_G(3)).pdop)
    r2 = plan_step(PlannerConfig(strategy="regional"), _G(2), UAV, [90.0, 0.0, 0.0])
    np.testing.assert_allclose(r2.next_pos_ugv_enu_m, [90.0, 0.0, 0.0], rtol=0, atol=1e-9)
    assert "no finite objective" in r2.reason
    empty = plan_step(PlannerConfig(strategy="greedy"), np.zeros((0, 4)), UAV, [90.0, 0, 0])
    assert "holding" in empty.reason


def test_covariance_objective_uses_the_filter_covariance():
    """A filter that is unsure only north-south wants a north-south range."""
    P = np.diag([0.01, 25.0, 0.01])
    cfg = PlannerConfig(strategy="regional", objective="covariance", keepout_radius_m=0.0)
    r = plan_step(cfg, _G(), UAV, [90.0, 0.0, 0.0], P_pos_enu_m2=P, sigma_uwb_m=0.05)
    dE, dN = r.target_enu_m[:2] - UAV[:2]
    assert abs(dN) == pytest.approx(25.0, abs=1e-9) and abs(dE) < 1e-9
    assert r.objective_value < np.trace(P)


def test_feasible_keeps_to_its_zone_not_to_the_circle_round_the_estimate():
    """Given a keep-out zone (the companion's: swept, per hypothesis, with the range's proof),
    ``feasible`` is not pushed out of the circle of the radius in force round the estimate
    -- that circle, grown by the estimate's sigma, drove the UGV outward epoch by epoch --;
    without a zone the circle is its keep-out and a UGV inside it backs out."""
    from coopnav_mav.core.planner.keepout import Zone

    cfg = PlannerConfig(strategy="feasible", keepout_radius_m=150.0, feasible_min_gain=1.0,
                        horizon_s=30.0)  # fmt: skip
    ugv = np.array([100.0, 0.0, 0.0])
    kw = dict(P_pos_enu_m2=np.diag([100.0, 100.0, 400.0]), sigma_uwb_m=0.05)
    held = plan_step(cfg, _G(), UAV, ugv, zone=Zone.swept([], 0.0), **kw)
    np.testing.assert_allclose(held.next_pos_ugv_enu_m, ugv, rtol=0, atol=1e-9)
    pushed = plan_step(cfg, _G(), UAV, ugv, **kw)
    assert np.hypot(*pushed.next_pos_ugv_enu_m[:2]) == pytest.approx(101.0, abs=1e-6)
