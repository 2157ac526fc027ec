"""``feasible``: only reachable, legal candidates; the path around the zone; the horizon;
and the comparison with the paper's two strategies in the paper's own configuration."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from coopnav_mav.core import dop, frames, masks
from coopnav_mav.core.orbits import NominalConstellation
from coopnav_mav.core.planner import PlannerConfig, make_objective, plan_step
from coopnav_mav.core.planner.feasible import feasible_candidates
from coopnav_mav.core.planner.keepout import heading_around, path_length_around
from sitl_sim.sampling import draw_origin_time


def G_with_variances(vE: float, vN: float, vU: float) -> np.ndarray:
    rows = []
    for axis, v in enumerate((vE, vN, vU)):
        for sgn in (-1.0, 1.0):
            r = np.zeros(4)
            r[axis] = sgn / np.sqrt(2.0 * v)
            r[3] = 1.0
            rows.append(r)
    return np.array(rows)


def test_path_length_around_the_disc_closed_form():
    """From (2R, 0) to (-2R, 0): two tangents of sqrt(3) R and an arc of pi/3 R."""
    R = 10.0
    L = path_length_around(np.array([20.0, 0.0]), np.array([[-20.0, 0.0]]), np.zeros(2), R)
    assert L[0] == pytest.approx(2 * np.sqrt(3) * R + np.pi / 3 * R, abs=1e-9)
    # A clear segment is straight.
    L2 = path_length_around(np.array([20.0, 0.0]), np.array([[20.0, 30.0]]), np.zeros(2), R)
    assert L2[0] == pytest.approx(30.0, abs=1e-9)


def test_path_length_is_straight_exactly_when_the_segment_clears_the_disc():
    rng = np.random.default_rng(0)
    c, R = np.array([3.0, -2.0]), 15.0
    p = c + np.array([25.0, 4.0])
    X = c + rng.uniform(-50, 50, (500, 2))
    X = X[np.hypot(*(X - c).T) >= R]
    L = path_length_around(p, X, c, R)
    straight = np.hypot(*(X - p).T)
    t = np.clip(((c - p) @ (X - p).T) / straight**2, 0.0, 1.0)
    clear = np.hypot(*(p + t[:, None] * (X - p) - c).T) >= R
    np.testing.assert_allclose(L[clear], straight[clear], rtol=0, atol=1e-9)
    assert np.all(L[~clear] > straight[~clear])


def test_walking_the_heading_covers_the_path_length():
    """Integrate small steps along heading_around: the walked length matches the formula
    and the walk never enters the disc."""
    c, R = np.zeros(2), 10.0
    p, x = np.array([25.0, 3.0]), np.array([-18.0, -4.0])
    L = path_length_around(p, x[None, :], c, R)[0]
    step, walked, pos = 0.01, 0.0, p.copy()
    while np.linalg.norm(x - pos) > step:
        pos = pos + step * heading_around(pos, x, c, R)
        r = np.hypot(*pos)
        if r < R:  # a step along the tangent leaves the circle by ~step^2 / 2R: snap back
            assert r > R - step**2
            pos = pos * (R / r)
        walked += step
        assert walked < 2 * L
    assert walked + np.linalg.norm(x - pos) == pytest.approx(L, abs=0.1)


def test_candidates_are_legal_and_reachable():
    fence = np.array([[-100.0, -100.0], [100.0, -100.0], [100.0, 100.0], [-100.0, 100.0]])
    cfg = PlannerConfig(strategy="feasible", geofence_enu_m=fence, reach_epochs=25)
    uav, ugv = np.array([10.0, 0.0, 30.0]), np.array([85.0, 20.0, -2.0])
    cands, length = feasible_candidates(cfg, uav, ugv)
    assert cands.shape[0] > 100
    assert np.all(np.hypot(*(cands[:, :2] - uav[:2]).T) >= 70.0 - 1e-9)
    assert np.all(MplPath(fence).contains_points(cands[:, :2]))
    assert np.all(length <= 25.0 + 1e-9)
    assert np.all(cands[:, 2] == -2.0)
    # Some boundary points on the circle are among them.
    assert np.any(np.abs(np.hypot(*(cands[:, :2] - uav[:2]).T) - 70.0) < 1e-9)


def test_horizon_averages_over_the_future_geometries():
    uav, ugv = np.array([0.0, 0.0, 30.0]), np.array([60.0, 60.0, 0.0])
    cfg = PlannerConfig(strategy="feasible", objective="pdop", reach_epochs=25)
    G_now, G_next = G_with_variances(30.0, 1.0, 1.0), G_with_variances(1.0, 30.0, 1.0)
    now = plan_step(cfg, G_now, uav, ugv)
    ahead = plan_step(cfg, G_now, uav, ugv, G_future=[G_next] * 4)
    obj = make_objective(cfg, G_now)
    mean = (
        obj.evaluate(uav, ahead.candidates_enu_m)
        + 4 * obj.with_geometry(G_next).evaluate(uav, ahead.candidates_enu_m)
    ) / 5
    np.testing.assert_allclose(ahead.candidate_values, mean, rtol=1e-12)
    # East-weak now: the target lines the range up east-west; north-weak ahead: north-south.
    dn, da = now.target_enu_m[:2] - uav[:2], ahead.target_enu_m[:2] - uav[:2]
    assert abs(dn[0]) > abs(dn[1])
    assert abs(da[1]) > abs(da[0])


def _building_geometries(n: int, seed: int):
    rng = np.random.default_rng(seed)
    con = NominalConstellation(("G",))
    out = []
    while len(out) < n:
        ot = draw_origin_time(rng)
        wall = rng.uniform(0, 2 * np.pi)
        rx = frames.lla2ecef(ot.lat_rad, ot.lon_rad, ot.h_m + 30.0)
        az, el, _ = frames.azel(con.states(ot.t_gps_s).pos_ecef_m, rx)
        vis = masks.preset("building", wall_az_rad=wall).visible(az, el)
        G = dop.geometry_matrix(frames.enu_from_azel(az[vis], el[vis]))
        if dop.dops(G).ok:
            out.append((G, rng.uniform(0, 2 * np.pi)))
    return out


def test_feasible_beats_the_papers_strategies_in_the_papers_configuration():
    """The regional grid lies inside the 70 m zone, so its target is never reachable and
    the UGV spends the run travelling toward it; greedy looks one step ahead.  ``feasible``
    optimises over where the UGV can be within a minute: over each run its mean PDOP is no
    worse than either, and it ends no worse than regional."""
    uav = np.array([0.0, 0.0, 30.0])
    mean = {"regional": [], "feasible": [], "greedy": []}
    final = {k: [] for k in mean}
    for G, ang in _building_geometries(6, seed=7):
        start = np.array([100 * np.cos(ang), 100 * np.sin(ang), 0.0])
        for strategy in mean:
            cfg, pos, vals = PlannerConfig(strategy=strategy, objective="pdop"), start.copy(), []
            for _ in range(120):
                r = plan_step(cfg, G, uav, pos)
                pos = r.next_pos_ugv_enu_m
                vals.append(r.objective_next)
            mean[strategy].append(np.mean(vals))
            final[strategy].append(vals[-1])
    m = {k: np.array(v) for k, v in mean.items()}
    assert np.all(m["feasible"] <= np.minimum(m["regional"], m["greedy"]) + 1e-3)
    assert np.median(m["regional"] - m["feasible"]) > 0.0
    assert np.all(np.array(final["feasible"]) <= np.array(final["regional"]) + 1e-3)


def test_commitment_is_measured_from_staying_where_the_ugv_is():
    """``feasible`` keeps its previous target unless the best beats it by more than
    ``feasible_commit`` of the best's gain over *staying*.  Inside a (widened) keep-out
    the UGV's own point is no candidate, so the first candidate is some lattice point:
    the rule must score the UGV's position itself."""
    cfg = PlannerConfig(strategy="feasible", objective="pdop", reach_epochs=25,
                        feasible_commit=0.5)  # fmt: skip
    G = G_with_variances(4.0, 9.0, 16.0)
    uav, ugv = np.array([0.0, 0.0, 30.0]), np.array([50.0, 0.0, 0.0])  # 50 m < 70 m
    cands, _ = feasible_candidates(cfg, uav, ugv)
    assert np.hypot(*(cands[0, :2] - ugv[:2])) > 1.0  # not where the UGV stands
    obj = make_objective(cfg, G)
    vals = obj.evaluate(uav, cands)
    best = int(np.argmin(vals))
    stay = float(obj.evaluate(uav, ugv[None])[0])
    limit_stay = vals[best] + cfg.feasible_commit * max(stay - vals[best], 0.0)
    limit_first = vals[best] + cfg.feasible_commit * max(vals[0] - vals[best], 0.0)
    lo, hi = sorted((limit_stay, limit_first))
    between = np.flatnonzero((vals > lo) & (vals < hi) & (vals > vals[best]))
    assert between.size, "no candidate tells the two rules apart"
    k = int(between[0])
    r = plan_step(cfg, G, uav, ugv, prev_target_enu_m=cands[k])
    kept = bool(np.allclose(r.target_enu_m[:2], cands[k, :2], rtol=0, atol=1e-9))
    assert kept == (vals[k] <= limit_stay)
