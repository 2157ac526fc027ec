"""Regionally optimal strategy (paper 3.3.2): the grid's analytic optimum, the step toward
it (Eq. 19-23 with the intended sign) and the paper's Fig. 11 boundary-following."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopnav_mav.core import dop, frames, masks
from coopnav_mav.core.orbits import NominalConstellation
from coopnav_mav.core.planner import PlannerConfig, plan_step
from coopnav_mav.core.planner.regional import regional_candidates, step_toward


def G_with_variances(vE: float, vN: float, vU: float) -> np.ndarray:
    """Rows whose position covariance is diag(vE, vN, vU), clock uncorrelated."""
    rows = []
    for axis, v in enumerate((vE, vN, vU)):
        for sgn in (-1.0, 1.0):
            r = np.zeros(4)
            r[axis] = sgn / np.sqrt(2.0 * v)
            r[3] = 1.0
            rows.append(r)
    return np.array(rows)


def building_G(t_offset_s: float = 300000.0) -> np.ndarray:
    rx = frames.lla2ecef(np.radians(39.63), np.radians(-79.95), 300.0)
    sats = NominalConstellation(("G",)).states(2200 * 604800.0 + t_offset_s)
    az, el, _ = frames.azel(sats.pos_ecef_m, rx)
    vis = masks.preset("building").visible(az, el)
    return dop.geometry_matrix(frames.enu_from_azel(az[vis], el[vis]))


NO_ZONE = PlannerConfig(strategy="regional", keepout_radius_m=0.0)


def test_grid_is_2601_cells_centred_under_the_uav():
    uav = np.array([13.0, -7.0, 30.0])
    g = regional_candidates(uav, -1.0, 50.0, 1.0)
    assert g.shape == (2601, 3)
    np.testing.assert_allclose(g[:, :2].mean(axis=0), uav[:2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(g[:, :2].min(axis=0), uav[:2] - 25.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g[:, 2], -1.0, rtol=0, atol=1e-9)


def test_vertical_weakness_targets_the_cell_under_the_uav():
    uav = np.array([13.0, -7.0, 30.0])
    r = plan_step(NO_ZONE, G_with_variances(1.0, 1.0, 25.0), uav, np.array([60.0, 40.0, 0.0]))
    np.testing.assert_allclose(r.target_enu_m, [13.0, -7.0, 0.0], rtol=0, atol=1e-9)


def test_east_weakness_targets_the_grid_edge_due_east_or_west():
    """u_E^2 = dE^2 / (dE^2 + dN^2 + h^2) is largest at dN = 0, |dE| = 25 m (the edge)."""
    uav = np.array([0.0, 0.0, 30.0])
    r = plan_step(NO_ZONE, G_with_variances(30.0, 1.0, 1.0), uav, np.array([60.0, 40.0, 0.0]))
    dE, dN = r.target_enu_m[:2] - uav[:2]
    assert abs(dN) < 1e-9 and abs(dE) == pytest.approx(25.0, abs=1e-9)


def test_paper_sign_steps_away_ours_toward():
    p, t = np.array([10.0, 5.0]), np.array([-3.0, 20.0])
    ours = step_toward(p, t, 1.0)
    dE, dN = p - t  # Eq. 19-20 as printed: current minus target
    psi = np.arctan2(dN, dE)
    printed = p + np.array([np.cos(psi), np.sin(psi)])
    d0 = np.linalg.norm(p - t)
    assert np.linalg.norm(ours - t) == pytest.approx(d0 - 1.0, abs=1e-9)
    assert np.linalg.norm(printed - t) == pytest.approx(d0 + 1.0, abs=1e-9)
    # Closer than a step: stop on the target rather than overshoot it.
    np.testing.assert_allclose(
        step_toward(p, p + [0.3, -0.2], 1.0), p + [0.3, -0.2], rtol=0, atol=1e-12
    )


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    radius=st.sampled_from([0.0, 20.0, 70.0]),
)
def test_regional_moves_toward_its_target(seed, radius):
    """No farther from the target after a step, by exactly min(d, dist) without a zone."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 9))
    az, el = rng.uniform(0, 2 * np.pi, n), rng.uniform(np.radians(10), np.radians(85), n)
    G = dop.geometry_matrix(frames.enu_from_azel(az, el))
    uav = np.r_[rng.uniform(-50, 50, 2), 30.0]
    ang = rng.uniform(0, 2 * np.pi)
    ugv = np.r_[
        uav[:2] + rng.uniform(radius, radius + 60) * np.array([np.cos(ang), np.sin(ang)]), 0
    ]
    d = float(rng.uniform(0.2, 3.0))
    cfg = PlannerConfig(strategy="regional", keepout_radius_m=radius, d_m=d)
    r = plan_step(cfg, G, uav, ugv)
    before = np.linalg.norm(ugv[:2] - r.target_enu_m[:2])
    after = np.linalg.norm(r.next_pos_ugv_enu_m[:2] - r.target_enu_m[:2])
    assert after <= before + 1e-9
    if radius == 0.0:
        assert after == pytest.approx(max(before - d, 0.0), abs=1e-9)
    assert np.linalg.norm(r.next_pos_ugv_enu_m - ugv) <= d * (1 + 1e-9)


def test_paper_configuration_drives_to_the_boundary_then_slides_along_it():
    """Fig. 11: the 50 m grid lies inside the 70 m zone, so the target is always inside it;
    the UGV reaches the circle and follows it to the point nearest the target."""
    G = building_G()
    uav = np.array([0.0, 0.0, 30.0])
    cfg = PlannerConfig(strategy="regional")
    pos = np.array([-100.0, -20.0, 0.0])
    rho, on_circle_from = [], None
    target = None
    for k in range(400):
        r = plan_step(cfg, G, uav, pos)
        target = r.target_enu_m
        assert np.hypot(*target[:2]) < 70.0  # the grid's optimum is inside the zone
        pos = r.next_pos_ugv_enu_m
        rho.append(np.hypot(*pos[:2]))
        if on_circle_from is None and abs(rho[-1] - 70.0) < 1e-6:
            on_circle_from = k
    assert on_circle_from is not None and on_circle_from < 60
    np.testing.assert_allclose(rho[on_circle_from:], 70.0, rtol=0, atol=1e-6)
    goal = 70.0 * target[:2] / np.hypot(*target[:2])
    assert np.linalg.norm(pos[:2] - goal) <= 1.0
