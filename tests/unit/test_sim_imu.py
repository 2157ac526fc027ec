"""IMU: a noiseless IMU through a strapdown mechanization reproduces the truth; error
statistics are the spec's; gravity matches normal gravity."""

import numpy as np
import pytest

from coopnav_mav.core.frames import OMEGA_E_RPS, LocalFrame, lla2ecef
from coopnav_mav.core.gravity import gravitation_ecef, gravity_ecef
from coopnav_mav.core.sensor_specs import IMU_PRESETS, ImuSpec
from sitl_sim.imu import ImuModel, ideal_imu, mean_imu
from sitl_sim.trajectory import Hover, Racetrack, truth_ecef

W_IE = np.array([0.0, 0.0, OMEGA_E_RPS])


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])  # fmt: skip


def _deriv(q, v, r, f, w):
    dq = 0.5 * _qmul(q, np.r_[0.0, w]) - 0.5 * _qmul(np.r_[0.0, W_IE], q)
    fe = _qmul(_qmul(q, np.r_[0.0, f]), q * np.array([1, -1, -1, -1]))[1:]
    return dq, fe + gravity_ecef(r) - 2 * np.cross(W_IE, v), v


def _mechanize(f_mean, w_mean, q, v, r, dt):
    """ECEF strapdown, RK4; inputs at the interval's start/middle/end from a quadratic
    through three consecutive interval means (a reference, not the filter's INS)."""
    fm = np.vstack((2 * f_mean[:1] - f_mean[1:2], f_mean))
    wm = np.vstack((2 * w_mean[:1] - w_mean[1:2], w_mean))

    def interp(m, k):
        g = (m[k + 1] - 2 * m[k] + m[k - 1]) / 2
        b = (m[k + 1] - m[k - 1]) / 2
        a = m[k] - g / 12
        return a - b / 2 + g / 4, a, a + b / 2 + g / 4

    for k in range(1, len(f_mean)):
        f0, f1, f2 = interp(fm, k)
        w0, w1, w2 = interp(wm, k)
        k1 = _deriv(q, v, r, f0, w0)
        k2 = _deriv(q + dt / 2 * k1[0], v + dt / 2 * k1[1], r + dt / 2 * k1[2], f1, w1)
        k3 = _deriv(q + dt / 2 * k2[0], v + dt / 2 * k2[1], r + dt / 2 * k2[2], f1, w1)
        k4 = _deriv(q + dt * k3[0], v + dt * k3[1], r + dt * k3[2], f2, w2)
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        q = q / np.linalg.norm(q)
        v = v + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        r = r + dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
    return q, v, r


@pytest.mark.slow
def test_noiseless_imu_reproduces_the_truth_through_a_mechanization():
    fr = LocalFrame(np.radians(39.6), np.radians(-79.9), 300.0)
    traj = Racetrack(lap_period_s=40.0)  # brisk: 15 m/s straights, tight turns
    dt, T = 0.01, 90.0
    n = int(T / dt)
    imu = ImuModel(IMU_PRESETS["perfect"], dt, seed=0)
    ch = imu.chunk(traj, fr, np.arange(1, n + 2) * dt)  # one look-ahead sample
    tr0 = truth_ecef(traj, fr, np.array([0.0]))
    q, v, r = _mechanize(
        ch.f_b_mps2, ch.w_ib_b_rps, tr0.q_b2e_wxyz()[0], tr0.vel_ecef_mps[0], tr0.pos_ecef_m[0], dt
    )
    trn = truth_ecef(traj, fr, np.array([n * dt]))
    assert np.linalg.norm(r - trn.pos_ecef_m[0]) < 1e-4  # contract: < 1 m over 600 s
    assert np.linalg.norm(v - trn.vel_ecef_mps[0]) < 1e-5
    dq = _qmul(trn.q_b2e_wxyz()[0] * np.array([1, -1, -1, -1]), q)
    assert 2 * np.linalg.norm(dq[1:]) < 1e-8


def test_static_imu_measures_gravity_and_earth_rate():
    fr = LocalFrame(np.radians(45.0), np.radians(10.0), 0.0)
    traj = Hover(sway_m=0.0, yaw_sway_rad=0.0, center_enu_m=(0.0, 0.0, 0.0))
    f, w = ideal_imu(traj, fr, np.array([0.0, 10.0]))
    g = np.linalg.norm(gravity_ecef(fr.origin_ecef_m))
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), g, rtol=1e-12)
    # FRD: up is -z; the J2 plumb line leans ~1.4e-6 rad from the ellipsoid normal
    np.testing.assert_allclose(f, np.tile([0.0, 0.0, -g], (2, 1)), atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), OMEGA_E_RPS, rtol=1e-12)
    # earth rate's vertical component w sin(lat) points up (body -z); north along x (yaw 0)
    assert w[0, 2] == pytest.approx(-OMEGA_E_RPS * np.sin(np.radians(45.0)), rel=1e-6)
    assert w[0, 0] == pytest.approx(OMEGA_E_RPS * np.cos(np.radians(45.0)), rel=1e-6)


def test_sample_is_the_interval_mean():
    fr = LocalFrame(0.5, 0.5, 0.0)
    traj = Racetrack(lap_period_s=30.0)
    t, dt = np.array([5.0, 17.3]), 0.01
    f, w = mean_imu(traj, fr, t, dt)
    s = np.linspace(-dt, 0.0, 2001)
    for i in range(2):
        fi, wi = ideal_imu(traj, fr, t[i] + s)
        np.testing.assert_allclose(f[i], np.trapezoid(fi, s, axis=0) / dt, atol=1e-9)
        np.testing.assert_allclose(w[i], np.trapezoid(wi, s, axis=0) / dt, atol=1e-11)


def test_gravity_matches_somigliana_normal_gravity():
    lat = np.radians([0.0, 30.0, 60.0, 90.0])
    r = lla2ecef(lat, 0.0, 0.0)
    ge, gp, e2, k = 9.7803253359, 9.8321849378, 6.69437999014e-3, 1.931852652e-3
    ref = ge * (1 + k * np.sin(lat) ** 2) / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    np.testing.assert_allclose(np.linalg.norm(gravity_ecef(r), axis=1), ref, atol=1.5e-4)
    assert ref[-1] == pytest.approx(gp, abs=1e-9)
    # gravitation points at the centre on the axis; gravity adds the centrifugal push
    assert np.linalg.norm(gravitation_ecef(r[:1]) - gravity_ecef(r[:1])) == pytest.approx(
        OMEGA_E_RPS**2 * r[0, 0], rel=1e-12
    )


def test_error_model_statistics():
    spec = ImuSpec(accel_bias_instab_sigma_mps2=1e-3, accel_bias_tau_s=20.0)
    dt = 0.01
    fr = LocalFrame(0.7, 0.2, 0.0)
    traj = Hover(sway_m=0.0, yaw_sway_rad=0.0)
    biases, scales = [], []
    for seed in range(30):
        m = ImuModel(spec, dt, seed)
        biases.append(m.accel_bias_const)
        scales.append(m.gyro_scale)
    assert np.std(biases) == pytest.approx(spec.accel_bias_const_sigma_mps2, rel=0.3)
    assert np.std(scales) == pytest.approx(spec.gyro_scale_sigma, rel=0.3)
    m = ImuModel(spec, dt, seed=11)
    t = np.arange(1, 20001) * dt
    ch = m.chunk(traj, fr, t)
    # measured - (1+s) true - bias = white noise of sigma VRW / sqrt(dt)
    white = ch.f_b_mps2 - (1 + m.accel_scale) * ch.f_true_mps2 - ch.accel_bias_mps2
    assert np.std(white) == pytest.approx(spec.accel_vrw_mps_rthz / np.sqrt(dt), rel=0.03)
    wg = ch.w_ib_b_rps - (1 + m.gyro_scale) * ch.w_true_rps - ch.gyro_bias_rps
    assert np.std(wg) == pytest.approx(spec.gyro_arw_rps_rthz / np.sqrt(dt), rel=0.03)
    gm = ch.accel_bias_mps2 - m.accel_bias_const
    a = np.sum(gm[1:] * gm[:-1]) / np.sum(gm[:-1] ** 2)
    assert -dt / np.log(a) == pytest.approx(20.0, rel=0.5)  # short run: loose; see test_sim_errors
    # chunking does not change the samples
    m2 = ImuModel(spec, dt, seed=11)
    parts = [m2.chunk(traj, fr, t[:777]), m2.chunk(traj, fr, t[777:])]
    np.testing.assert_allclose(
        np.vstack([p.f_b_mps2 for p in parts]), ch.f_b_mps2, rtol=0, atol=1e-12
    )
