"""The ``filter`` objective (feasible's default): closed forms of the joint (UAV position,
anchor error) update, the value of a new line of sight, and the linearisation penalty."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from coopnav_mav.core import dop, frames
from coopnav_mav.core.planner import PlannerConfig, make_objective, plan_step
from coopnav_mav.core.planner.information import (
    curvature_var,
    joint_prior,
    trace_after_range,
)

E, N, U = np.eye(3)
SIG = 0.05


def _tr(Z0, u, rho):
    return trace_after_range(Z0, np.atleast_2d(u), np.atleast_1d(float(rho)), SIG)[0]


def test_one_range_closed_form_without_anchor_error():
    """P = diag(100, 1, 1), a range along east far away (curvature negligible):
    tr = 102 - 100^2 / (100 + sigma^2); along north: 102 - 1 / (1 + sigma^2)."""
    Z0 = joint_prior(np.diag([100.0, 1.0, 1.0]), None)
    rho = 1e6
    assert _tr(Z0, E, rho) == pytest.approx(102.0 - 1e4 / (100.0 + SIG**2), abs=1e-6)
    assert _tr(Z0, N, rho) == pytest.approx(102.0 - 1.0 / (1.0 + SIG**2), abs=1e-6)


def test_candidate_along_the_weak_direction_beats_a_well_known_one():
    """East is the filter's weak axis: a UGV due west of the UAV (range along east) leaves
    a smaller trace than one due south (range along north), with the anchor's 1.5 m."""
    P = np.diag([60.0, 4.0, 9.0])
    A = np.diag([1.5**2, 1.5**2, 3.0**2])
    cfg = PlannerConfig(strategy="feasible")
    G = dop.geometry_matrix(frames.enu_from_azel(np.radians([0, 90, 180, 270, 0]),
                                                 np.radians([30, 30, 30, 30, 89])))  # fmt: skip
    obj = make_objective(cfg, G, P, SIG, A)
    uav = np.array([0.0, 0.0, 30.0])
    west, south = np.array([-100.0, 0.0, 0.0]), np.array([0.0, -100.0, 0.0])
    v = obj.evaluate(uav, np.vstack((west, south)))
    assert v[0] < v[1] - 10.0
    # The anchor's error bounds the gain: with A the trace cannot drop below P's without
    # the east variance falling under the anchor's along-range variance.
    u = dop.uwb_unit_vectors(uav, west[None, :])[0]
    assert v[0] > np.trace(P) - P[0, 0] + 0.5 * float(u @ A @ u)


def test_joint_update_matches_filterpy_on_the_six_states():
    """The candidate's trace is the Kalman update of the (dr, b) state with row [u, -u] and
    noise sigma^2 + var c: the same as filterpy's on the 6x6 prior."""
    rng = np.random.default_rng(4)
    B = rng.normal(size=(3, 3))
    P = B @ B.T * 20 + np.eye(3)
    A = np.diag([2.0, 2.0, 5.0])
    u0 = np.array([0.6, 0.8, 0.0])
    Z0 = joint_prior(P, A, u0, 80.0, SIG)
    u = np.array([[0.0, 0.96, 0.28]])
    rho = np.array([60.0])
    Q = Z0[:3, :3] - Z0[:3, 3:] - Z0[3:, :3] + Z0[3:, 3:]
    kf = KalmanFilter(dim_x=6, dim_z=1)
    kf.P = Z0.copy()
    kf.H = np.concatenate((u, -u), axis=1)
    kf.R = np.array([[SIG**2 + curvature_var(Q, u, rho)[0]]])
    kf.update(np.zeros(1))
    ours = trace_after_range(Z0, u, rho, SIG)[0]
    assert ours == pytest.approx(np.trace(kf.P[:3, :3]), rel=1e-12)


def test_a_repeated_line_of_sight_gains_less_than_a_new_one():
    """After a range along east (already in the filter), the same direction again adds only
    the radio's 5 cm against the anchor's metres; north, a new direction, adds a lot."""
    P = np.diag([25.0, 25.0, 25.0])
    A = np.diag([4.0, 4.0, 4.0])
    rho = 1e6  # no curvature
    first = joint_prior(P, A)
    gain_first = np.trace(P) - _tr(first, E, rho)
    Z0 = joint_prior(P, A, E, rho, SIG)
    before = np.trace(Z0[:3, :3])
    gain_same = before - _tr(Z0, E, rho)
    gain_new = before - _tr(Z0, N, rho)
    assert gain_first == pytest.approx(25.0**2 / (25.0 + 4.0 + SIG**2), abs=1e-9)
    assert gain_same < 1e-3 * gain_first  # a parked geometry adds (almost) none
    assert gain_new == pytest.approx(gain_first, rel=1e-9)  # north untouched by the first
    # a direction in between gains in between
    mid = (E + N) / np.sqrt(2.0)
    assert gain_same < before - _tr(Z0, mid, rho) < gain_new


def test_linearisation_penalty_closed_form_and_growth_as_the_range_shrinks():
    """Isotropic Q = s^2 I: the cross-range plane holds two variances s^2, so
    var c = 2 s^4 / (2 rho^2) = s^4 / rho^2; and the range's value falls as rho shrinks."""
    s2 = 400.0  # a 20 m sigma across the line of sight
    u = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
    for rho in (10.0, 50.0, 200.0):
        np.testing.assert_allclose(curvature_var(s2 * np.eye(3), u, np.full(2, rho)),
                                   s2**2 / rho**2, rtol=1e-12, atol=0)  # fmt: skip
    # along-range variance only (Q = s^2 u u^T): nothing across, no penalty
    assert curvature_var(s2 * np.outer(u[1], u[1]), u[1:], np.array([5.0]))[0] == pytest.approx(
        0.0, abs=1e-9
    )
    Z0 = joint_prior(s2 * np.eye(3), None)
    vals = [_tr(Z0, E, rho) for rho in (1000.0, 200.0, 80.0, 30.0)]
    assert all(a < b for a, b in zip(vals, vals[1:], strict=False))
    assert vals[0] == pytest.approx(2 * s2 + s2 * SIG**2 / (s2 + SIG**2), rel=1e-2)


def test_plan_step_uses_the_previous_range_and_the_anchor():
    """``feasible`` with ``filter``: once the filter holds the UGV's line of sight, staying
    is worth (almost) nothing and the UGV moves to change it."""
    G = dop.geometry_matrix(frames.enu_from_azel(np.radians([10, 100, 200, 300, 45]),
                                                 np.radians([20, 40, 25, 60, 80])))  # fmt: skip
    uav, ugv = np.array([0.0, 0.0, 30.0]), np.array([90.0, 0.0, 0.0])
    P = np.diag([16.0, 16.0, 36.0])
    A = np.diag([1.0, 1.0, 4.0])
    cfg = PlannerConfig(strategy="feasible", horizon_s=30.0)
    kw = dict(P_pos_enu_m2=P, sigma_uwb_m=SIG, anchor_cov_enu_m2=A)
    fresh = plan_step(cfg, G, uav, ugv, **kw)
    held = plan_step(cfg, G, uav, ugv, prev_anchor_enu_m=ugv, **kw)
    assert held.objective == fresh.objective == "filter"
    # a first range from here is worth metres^2; once it is in, the same one is worth ~0
    assert np.trace(P) - fresh.objective_now > 5.0
    d = uav - ugv
    Z0 = joint_prior(P, A, d / np.linalg.norm(d), np.linalg.norm(d), np.hypot(SIG, 0.3))
    # the same range again adds only its white noise against the anchor error (0.1 m^2)
    assert 0.0 < np.trace(Z0[:3, :3]) - held.objective_now < 0.2
    # over the horizon, staying (row 0) is beaten by moving to change the line of sight
    assert held.candidate_values[0] > held.objective_value + 1.0
    assert not np.allclose(held.target_enu_m, ugv)
    assert np.linalg.norm(held.next_pos_ugv_enu_m - ugv) == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(ValueError, match="anchor_cov_enu_m2"):
        plan_step(cfg, G, uav, ugv, P_pos_enu_m2=P, anchor_cov_enu_m2=np.eye(2))
