"""The ``filter`` objective (feasible's default): closed forms of the joint (UAV position,
anchor error) update, the value of a new line of sight, and the linearisation penalty."""

from __future__ import annotations

from dataclasses import replace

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
    kf.R = np.array([[SIG**2 + curvature_var(Q, u, rho, SIG**2)[0]]])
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
    # over the horizon, staying (row 0) is beaten by moving to change the line of sight ...
    eager = plan_step(cfg, G, uav, ugv, prev_anchor_enu_m=ugv, **kw)  # the default: any gain
    gain = eager.candidate_values[0] - eager.objective_value
    assert gain > 1.0
    assert not np.allclose(eager.target_enu_m, ugv)
    assert np.linalg.norm(eager.next_pos_ugv_enu_m - ugv) == pytest.approx(1.0, abs=1e-9)
    # ... by less than a 5 % share worth moving for: a UGV told to want that stays
    cautious = replace(cfg, feasible_min_gain=0.05)
    assert gain < cautious.feasible_min_gain * eager.candidate_values[0]
    stay = plan_step(cautious, G, uav, ugv, prev_anchor_enu_m=ugv, **kw)
    np.testing.assert_allclose(stay.next_pos_ugv_enu_m, ugv, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="anchor_cov_enu_m2"):
        plan_step(cfg, G, uav, ugv, P_pos_enu_m2=P, anchor_cov_enu_m2=np.eye(2))


def test_the_curvature_is_taken_under_the_ranges_own_posterior():
    """A ridge (three satellites: Q = s^2 r r^T) crossed by the range is pinned by the
    range's linear part: no spread is left across it, so no curvature penalty, however long
    the ridge; the prior's Gelb term would be s^4 (1 - (u.r)^2)^2 / (2 rho^2).  With the
    range's own noise the residual is Q+ = s^2 R0 / (s^2 (u.r)^2 + R0) r r^T."""
    r = np.array([0.0, 0.6, -0.8])
    u = np.array([[0.0, 0.8, 0.6]])  # u . r = 0: along the ridge the range sees nothing
    u2 = np.array([[0.0, 1.0, 0.0]])  # u . r = 0.6
    s2, rho, R0 = 100.0**2, 80.0, 0.3**2
    Q = s2 * np.outer(r, r)
    assert curvature_var(Q, u, np.array([rho]))[0] == pytest.approx(s2**2 / (2 * rho**2))
    qp = s2 * R0 / (s2 * 0.36 + R0)  # what is left along r
    perp = 1.0 - 0.36  # |Pi r|^2
    want = (qp * perp) ** 2 / (2 * rho**2)
    got = curvature_var(Q, u2, np.array([rho]), R0)[0]
    assert got == pytest.approx(want, rel=1e-9)
    assert got < 1e-5  # against the prior's 7.8e4 m^2


def test_the_gnss_covariance_keeps_a_three_satellite_ridge():
    """Five satellites: sigma^2 (G^T G)^-1 within the prior's share, sigma^2 GDOP^2 / V.  Three: the
    directions they see keep their metres, the ridge (the position part of G's null space)
    gets the weak prior's 100 m, not an isotropic guess."""
    from coopnav_mav.core.planner.information import DEGENERATE_VAR_M2
    from coopnav_mav.core.planner.objective import gnss_cov, gnss_ridge

    az = np.radians([10, 100, 200, 300, 45])
    el = np.radians([20, 40, 25, 60, 80])
    G5 = dop.geometry_matrix(frames.enu_from_azel(az, el))
    H = np.linalg.inv(G5.T @ G5)
    want = 5.0**2 * H[:3, :3]
    share = 5.0**2 * np.trace(H) / DEGENERATE_VAR_M2
    assert share < 0.05
    np.testing.assert_allclose(gnss_cov(G5, 5.0), want, rtol=share, atol=0)
    G3 = G5[:3]
    C = gnss_cov(G3, 5.0)
    null = np.linalg.svd(G3)[2][-1]  # (pos, clock) the three pseudoranges do not see
    ridge = null[:3] / np.linalg.norm(null[:3])
    lam, V = np.linalg.eigh(C)
    assert abs(V[:, -1] @ ridge) > 0.99
    assert 0.1 * DEGENERATE_VAR_M2 < lam[-1] < 2.0 * DEGENERATE_VAR_M2
    assert lam[1] < 0.05 * DEGENERATE_VAR_M2  # the seen directions stay metres
    assert np.all(np.isfinite(C))
    # what the satellites alone say along that ridge: nothing with three, the same
    # direction's variance with five
    r3, lam3 = gnss_ridge(G3, 5.0)
    assert abs(r3 @ ridge) > 0.99 and lam3 > 100.0 * DEGENERATE_VAR_M2  # kilometres
    r5, lam5 = gnss_ridge(G5, 5.0)
    # the position information with the clock eliminated is the inverse of the marginal
    assert lam5 == pytest.approx(1.0 / float(r5 @ np.linalg.solve(want, r5)), rel=1e-9)


def test_the_second_root_closed_form_and_symmetry():
    """``s = -2 d . r``: from the true place and from its second root the same separation;
    ``q = w / (1 + w)``, ``w = exp(-s^2 / 2 lambda)`` (half when the satellites cannot tell,
    none when they can)."""
    from coopnav_mav.core.planner.information import second_root_cost, second_root_now

    anchor = np.array([90.0, 0.0, 0.0])
    uav = np.array([0.0, 0.0, 30.0])
    ridge = (np.array([0.0, 0.0, 1.0]), 80.0**2)
    off, q0 = second_root_now(uav, anchor, ridge)
    s = -2.0 * (uav - anchor)[2]
    np.testing.assert_allclose(off, [0.0, 0.0, s], rtol=0, atol=1e-9)
    w = np.exp(-0.5 * s * s / 80.0**2)
    assert q0 == pytest.approx(w / (1 + w), rel=1e-12)
    # the mirror is on the same sphere, and its own second root is the true place
    assert np.linalg.norm(uav + off - anchor) == pytest.approx(np.linalg.norm(uav - anchor))
    back, q1 = second_root_now(uav + off, anchor, ridge)
    np.testing.assert_allclose(uav + off + back, uav, rtol=0, atol=1e-9)
    assert q1 == pytest.approx(q0, rel=1e-12)
    assert second_root_cost(uav - anchor, ridge) == pytest.approx(q0 * s * s, rel=1e-12)
    # a sound sky (5 m) tells 60 m apart: nothing left
    assert second_root_cost(uav - anchor, (ridge[0], 25.0)) < 1e-12
    # three satellites (nothing along the ridge): a coin toss
    inf = second_root_cost(uav - anchor, (ridge[0], np.inf))
    assert inf == pytest.approx(0.5 * s * s, rel=1e-12)


def test_on_a_ridge_the_horizon_prefers_the_near_ugv():
    """Three satellites, a near-vertical ridge: a range from far away is nearly horizontal
    and its second root lies tens of metres up the ridge from the UAV; from near the keep-out
    the two roots lie close.  The horizon's score ranks near above far (the drift outward
    that carried the UAV's error with it); with a sound sky the term vanishes."""
    from coopnav_mav.core.planner.information import horizon_trace

    r = np.array([0.2, 0.0, -0.98])
    r /= np.linalg.norm(r)
    P_ss = 100.0**2 * np.outer(r, r) + np.diag([9.0, 9.0, 9.0])
    P = 3.0**2 * np.eye(3)
    A = np.diag([1.0, 1.0, 4.0])
    Z0 = joint_prior(P, A)
    J = 12
    dt = np.full(J, 5.0)
    uav = np.tile([0.0, 0.0, 30.0], (J, 1))
    ds = np.array([75.0, 300.0])
    plans = np.zeros((2, J, 3))
    plans[:, :, 0] = ds[:, None]
    vals = horizon_trace(Z0, uav, plans, dt, P_ss, 120.0, A, 120.0, 0.3, 1.0, 500.0,
                         plans[0, 0])  # fmt: skip
    assert vals[0] < vals[1]
