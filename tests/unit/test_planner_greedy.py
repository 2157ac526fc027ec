"""Locally greedy strategy (paper 3.3.1): candidates of Eq. 12 and the analytic optimum.

Constructed geometries have a diagonal position covariance ``diag(vE, vN, vU)`` with the
clock uncorrelated.  If two variances are equal (``s``) and the third is ``S > s``, the
PDOP reduction from a unit range direction ``u`` is ``(s^2 + (S^2 - s^2) x) / (1 + s +
(S - s) x)`` with ``x`` the squared component of ``u`` along the weak axis, which increases
with ``x``: the best candidate is the one whose line of sight to the UAV is most aligned
with the weak axis, a purely geometric choice we can compute without any DOP code.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopnav_mav.core.planner import PlannerConfig, plan_step
from coopnav_mav.core.planner.greedy import greedy_candidates, heading_units


def G_with_variances(vE: float, vN: float, vU: float) -> np.ndarray:
    """Six rows whose normal matrix is diag(1/vE, 1/vN, 1/vU, 6): H_pos = diag(vE, vN, vU)."""
    rows = []
    for axis, v in enumerate((vE, vN, vU)):
        a = 1.0 / np.sqrt(2.0 * v)
        for sgn in (-1.0, 1.0):
            r = np.zeros(4)
            r[axis] = sgn * a
            r[3] = 1.0
            rows.append(r)
    return np.array(rows)


def test_constructed_geometry_has_the_intended_covariance():
    H = np.linalg.inv(G_with_variances(4.0, 1.0, 9.0).T @ G_with_variances(4.0, 1.0, 9.0))
    np.testing.assert_allclose(np.diag(H)[:3], [4.0, 1.0, 9.0])
    np.testing.assert_allclose(H[:3, :3], np.diag([4.0, 1.0, 9.0]), atol=1e-12)


def test_headings_are_n_distinct_on_0_2pi_and_candidates_d_away():
    u = heading_units(10)
    psi = np.mod(np.arctan2(u[:, 1], u[:, 0]), 2 * np.pi)
    np.testing.assert_allclose(psi, 2 * np.pi * np.arange(10) / 10, atol=1e-12)
    ugv = np.array([12.0, -7.0, 1.5])
    c = greedy_candidates(ugv, 2.5, 10)
    np.testing.assert_allclose(np.linalg.norm(c[:, :2] - ugv[:2], axis=1), 2.5, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c[:, 2], 1.5, rtol=0, atol=1e-9)


@pytest.mark.parametrize("bearing_deg", [0.0, 37.0, 100.0, 181.0, 250.0, 300.0])
def test_vertical_weakness_picks_the_candidate_nearest_the_uav(bearing_deg):
    """Weak up axis: the most vertical line of sight, i.e. the least horizontal distance."""
    G = G_with_variances(1.0, 1.0, 25.0)
    uav = np.array([5.0, -3.0, 30.0])
    b = np.radians(bearing_deg)
    ugv = uav + np.array([90.0 * np.cos(b), 90.0 * np.sin(b), -30.0])
    cfg = PlannerConfig(strategy="greedy", keepout_radius_m=0.0)
    r = plan_step(cfg, G, uav, ugv)
    cands = greedy_candidates(ugv, 1.0, 10)
    expect = int(np.argmin(np.linalg.norm(cands[:, :2] - uav[:2], axis=1)))
    np.testing.assert_allclose(r.target_enu_m, cands[expect], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.next_pos_ugv_enu_m, cands[expect], rtol=0, atol=1e-9)
    assert r.objective_value == pytest.approx(r.candidate_values.min())
    assert r.objective_next == pytest.approx(r.objective_value)


@pytest.mark.parametrize("ugv_en", [(-50.0, 40.0), (35.0, 80.0), (60.0, -20.0), (-10.0, -75.0)])
def test_east_weakness_picks_the_most_east_aligned_line_of_sight(ugv_en):
    G = G_with_variances(30.0, 1.0, 1.0)
    uav = np.array([0.0, 0.0, 30.0])
    ugv = np.array([ugv_en[0], ugv_en[1], 0.0])
    r = plan_step(PlannerConfig(strategy="greedy", keepout_radius_m=0.0), G, uav, ugv)
    cands = greedy_candidates(ugv, 1.0, 10)
    dv = uav - cands
    x_east = dv[:, 0] ** 2 / np.einsum("ij,ij->i", dv, dv)
    np.testing.assert_allclose(
        r.next_pos_ugv_enu_m, cands[int(np.argmax(x_east))], rtol=0, atol=1e-9
    )


def test_greedy_always_moves_d_and_respects_the_keepout_zone():
    G = G_with_variances(1.0, 1.0, 25.0)  # wants to close in on the UAV
    uav = np.array([0.0, 0.0, 30.0])
    pos = np.array([75.0, 10.0, 0.0])
    cfg = PlannerConfig(strategy="greedy")
    for _ in range(30):
        r = plan_step(cfg, G, uav, pos)
        assert np.linalg.norm(r.next_pos_ugv_enu_m - pos) <= 1.0 + 1e-9
        assert np.hypot(*r.next_pos_ugv_enu_m[:2]) >= 70.0 - 1e-7
        pos = r.next_pos_ugv_enu_m
    assert np.hypot(*pos[:2]) == pytest.approx(70.0, abs=1e-6)
    assert "keep-out" in r.reason
