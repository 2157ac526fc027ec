"""Strapdown mechanization, quaternion utilities and the error-state process model."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopnav_mav.core import ins, process
from coopnav_mav.core.frames import LocalFrame, R_ned2ecef
from coopnav_mav.core.gravity import gravity_ecef
from coopnav_mav.core.sensor_specs import ClockSpec, ImuSpec
from sitl_sim.imu import mean_imu
from sitl_sim.trajectory import Hover, Loiter, Racetrack, truth_ecef

FRAME = LocalFrame(math.radians(39.63), math.radians(-79.95), 300.0)
DT = 0.01

angles = st.floats(-math.pi, math.pi, allow_nan=False)
small = st.floats(-1.0, 1.0, allow_nan=False)


# --------------------------------------------------------------------------- quaternions
@settings(max_examples=60, deadline=None)
@given(st.lists(small, min_size=3, max_size=3), st.floats(0.0, 3.1))
def test_rotvec_quat_dcm_round_trip(axis, angle):
    a = np.array(axis)
    if np.linalg.norm(a) < 1e-3:
        a = np.array([0.0, 0.0, 1.0])
    phi = angle * a / np.linalg.norm(a)
    q = ins.quat_from_rotvec(phi)
    assert np.isclose(np.linalg.norm(q), 1.0)
    np.testing.assert_allclose(ins.rotvec_from_quat(q), phi, atol=1e-9)
    C = ins.quat_to_dcm(q)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(ins.quat_to_dcm(ins.dcm_to_quat(C)), C, atol=1e-12)
    # Rodrigues: C = I + sin(a) K + (1 - cos(a)) K^2
    K = ins.skew(phi / max(angle, 1e-300)) if angle > 0 else np.zeros((3, 3))
    np.testing.assert_allclose(
        C, np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K, atol=1e-12
    )


@settings(max_examples=40, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles, st.floats(-1.4, 1.4), angles)
def test_euler_round_trip(roll, pitch, yaw, lat, lon):
    q = ins.q_b2e_from_euler(roll, pitch, yaw, lat, lon)
    r2, p2, y2 = ins.euler_from_q_b2e(q, lat, lon)
    np.testing.assert_allclose(
        ins.quat_to_dcm(ins.q_b2e_from_euler(r2, p2, y2, lat, lon)), ins.quat_to_dcm(q), atol=1e-9
    )


def test_quat_mul_composes_rotations():
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = ins.quat_from_rotvec(rng.normal(size=3))
        q = ins.quat_from_rotvec(rng.normal(size=3))
        np.testing.assert_allclose(
            ins.quat_to_dcm(ins.quat_mul(p, q)), ins.quat_to_dcm(p) @ ins.quat_to_dcm(q), atol=1e-12
        )
        v = rng.normal(size=3)
        np.testing.assert_allclose(ins.quat_rotate(p, v), ins.quat_to_dcm(p) @ v, atol=1e-12)


def test_levelling_recovers_roll_and_pitch():
    lat, lon = FRAME.lat0_rad, FRAME.lon0_rad
    roll, pitch, yaw = 0.1, -0.2, 1.0
    Cbn = ins.dcm_from_euler_ned(roll, pitch, yaw)
    f_b = Cbn.T @ np.array([0.0, 0.0, -9.8])  # at rest the specific force points up
    q = ins.level_attitude(f_b, yaw, lat, lon)
    np.testing.assert_allclose(ins.euler_from_q_b2e(q, lat, lon), (roll, pitch, yaw), atol=1e-12)


def test_gravity_gradient_matches_finite_difference():
    r = FRAME.origin_ecef_m + np.array([10.0, -20.0, 30.0])
    G = ins.gravity_gradient_ecef(r)
    h = 10.0
    num = np.column_stack(
        [(gravity_ecef(r + h * e) - gravity_ecef(r - h * e)) / (2 * h) for e in np.eye(3)]
    )
    np.testing.assert_allclose(G, num, atol=3e-8)  # J2's share of the gradient: ~1e-8 /s^2


# ------------------------------------------------------------------------ mechanization
def run_truth(traj, duration_s: float, dt: float = DT):
    t = np.arange(1, int(round(duration_s / dt)) + 1) * dt
    f, w = mean_imu(traj, FRAME, t, dt)
    tr0 = truth_ecef(traj, FRAME, np.array([0.0]))
    nav = ins.Strapdown(0.0, tr0.pos_ecef_m[0], tr0.vel_ecef_mps[0], tr0.q_b2e_wxyz()[0])
    for tk, a, b in zip(t.tolist(), f.tolist(), w.tolist(), strict=True):
        nav.step(tk, dt, a[0], a[1], a[2], b[0], b[1], b[2])
    return nav, truth_ecef(traj, FRAME, np.array([duration_s]))


@pytest.mark.parametrize("traj", [Racetrack(), Loiter(radius_m=15.0, period_s=60.0), Hover()])
def test_noiseless_imu_reproduces_truth_over_600_s(traj):
    nav, tr = run_truth(traj, 600.0)
    assert np.linalg.norm(nav.pos() - tr.pos_ecef_m[0]) < 1.0
    assert np.linalg.norm(nav.vel() - tr.vel_ecef_mps[0]) < 0.01
    assert np.linalg.norm(ins.attitude_error_rotvec(tr.q_b2e_wxyz()[0], nav.quat())) < 1e-6


def test_truth_check_is_sensitive():
    """A gyro error of 1e-6 rad/s (0.2 deg/h, 1/70 of the Earth's rate) makes the same check
    fail within 120 s (g b t^3 / 6 ~ 2.8 m): a missing Earth-rate or Coriolis term would be
    caught."""
    traj = Hover()
    t = np.arange(1, 12001) * DT
    f, w = mean_imu(traj, FRAME, t, DT)
    tr0 = truth_ecef(traj, FRAME, np.array([0.0]))
    nav = ins.Strapdown(0.0, tr0.pos_ecef_m[0], tr0.vel_ecef_mps[0], tr0.q_b2e_wxyz()[0])
    nav.bg = [1e-6, 0.0, 0.0]
    for tk, a, b in zip(t.tolist(), f.tolist(), w.tolist(), strict=True):
        nav.step(tk, DT, *a, *b)
    tr = truth_ecef(traj, FRAME, np.array([120.0]))
    assert np.linalg.norm(nav.pos() - tr.pos_ecef_m[0]) > 1.0


# ----------------------------------------------------------------------- process model
def _propagate(nav: ins.Strapdown, f, w, t0: float):
    for k, (a, b) in enumerate(zip(f, w, strict=True)):
        nav.step(t0 + (k + 1) * DT, DT, *a, *b)


def _copy(nav: ins.Strapdown) -> ins.Strapdown:
    out = ins.Strapdown(nav.t, nav.r, nav.v, nav.q)
    out.ba, out.bg = list(nav.ba), list(nav.bg)
    return out


def test_transition_matches_perturbed_mechanization():
    """Phi from F (10 Hz sub-steps) predicts how a small error grows through the nonlinear
    mechanization over 2 s of a turning flight: the error-state signs and terms are right."""
    traj = Racetrack()
    t = np.arange(1, 201) * DT + 20.0
    f, w = mean_imu(traj, FRAME, t, DT)
    f, w = f.tolist(), w.tolist()
    tr0 = truth_ecef(traj, FRAME, np.array([20.0]))
    base = ins.Strapdown(20.0, tr0.pos_ecef_m[0], tr0.vel_ecef_mps[0], tr0.q_b2e_wxyz()[0])
    dx = np.zeros(18)
    dx[process.ATT] = [2e-3, -1e-3, 1.5e-3]
    dx[process.VEL] = [0.05, -0.03, 0.02]
    dx[process.POS] = [1.0, -2.0, 0.5]
    dx[process.BA] = [0.02, -0.01, 0.015]
    dx[process.BG] = [2e-4, -1e-4, 3e-4]
    # truth = estimate + error: the "true" INS runs with the perturbed state
    true = _copy(base)
    true.correct(dx[0:3], dx[3:6], dx[6:9], np.zeros(3), np.zeros(3))
    # a bias error dba means the estimate subtracts too little: true bias = est + dba
    true.ba = list(dx[9:12])
    true.bg = list(dx[12:15])
    acc = process.CoreAccumulator(ImuSpec(), ClockSpec(), 0.0)
    C_prev = base.dcm()
    for k in range(0, 200, 10):
        _propagate(base, f[k : k + 10], w[k : k + 10], base.t)
        dv, dt = base.take_increments()
        C = base.dcm()
        acc.substep(0.5 * (C + C_prev), dv / dt, ins.gravity_gradient_ecef(base.pos()), dt)
        C_prev = C
    _propagate(true, f, w, 20.0)
    pred = acc.Phi @ dx
    err = np.zeros(15)
    err[0:3] = ins.attitude_error_rotvec(true.quat(), base.quat())
    err[3:6] = true.vel() - base.vel()
    err[6:9] = true.pos() - base.pos()
    err[9:12] = dx[9:12]
    err[12:15] = dx[12:15]
    # second-order residue of errors this size: ~1e-6 rad, ~1e-3 m/s, ~1e-3 m
    np.testing.assert_allclose(pred[0:3], err[0:3], atol=2e-6)
    np.testing.assert_allclose(pred[3:6], err[3:6], rtol=0, atol=3e-3)
    np.testing.assert_allclose(pred[6:9], err[6:9], rtol=0, atol=3e-3)
    # and the growth itself is large compared with those tolerances
    assert np.linalg.norm(err[3:6] - dx[3:6]) > 10 * 3e-3


def test_covariance_at_10_hz_matches_100_hz():
    """Accumulating the transition at 10 Hz keeps the covariance within 1 % of a 100 Hz
    propagation over 30 s of a turning flight (the choice the navigator makes)."""
    traj = Racetrack()
    n = 3000
    t = np.arange(1, n + 1) * DT
    f, w = mean_imu(traj, FRAME, t, DT)
    f, w = f.tolist(), w.tolist()
    tr0 = truth_ecef(traj, FRAME, np.array([0.0]))
    P0 = np.diag([1e-4] * 3 + [0.01] * 3 + [1.0] * 3 + [4e-4] * 3 + [2.5e-7] * 3 + [100, 1, 0.01])
    out = []
    for every in (1, 10):
        nav = ins.Strapdown(0.0, tr0.pos_ecef_m[0], tr0.vel_ecef_mps[0], tr0.q_b2e_wxyz()[0])
        acc = process.CoreAccumulator(ImuSpec(), ClockSpec(), 1e-9)
        for k in range(0, n, every):
            _propagate(nav, f[k : k + every], w[k : k + every], nav.t)
            dv, dt = nav.take_increments()
            acc.substep(nav.dcm(), dv / dt, ins.gravity_gradient_ecef(nav.pos()), dt)
        out.append(acc.Phi @ P0 @ acc.Phi.T + acc.Q)
    d100, d10 = np.diag(out[0]), np.diag(out[1])
    np.testing.assert_allclose(d10, d100, rtol=0.01)


def test_clock_noise_is_the_exact_integral():
    c = ClockSpec()
    Q = process.clock_Qd(c, 2.0)
    expect = np.array(
        [
            [c.q_bias_m2ps * 2 + c.q_drift_m2ps3 * 8 / 3, c.q_drift_m2ps3 * 2],
            [c.q_drift_m2ps3 * 2, c.q_drift_m2ps3 * 2],
        ]
    )
    np.testing.assert_allclose(Q, expect, rtol=1e-12)


def test_F_attitude_block_is_earth_rate():
    C = R_ned2ecef(0.3, 0.2)
    F = process.core_F(C, np.array([0.0, 0.0, 9.8]), np.zeros((3, 3)))
    w = np.array([0.0, 0.0, 7.2921151467e-5])
    np.testing.assert_allclose(F[0:3, 0:3] @ np.array([1.0, 0, 0]), -np.cross(w, [1.0, 0, 0]))
    np.testing.assert_allclose(
        F[3:6, 0:3] @ np.array([1.0, 0, 0]), -np.cross([0, 0, 9.8], [1.0, 0, 0])
    )
