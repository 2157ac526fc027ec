"""Error processes: statistics recovered from long runs, and seed-stream independence."""

import numpy as np
import pytest

from coopnav_mav.core import frames
from coopnav_mav.core.orbits import nominal_for
from coopnav_mav.core.sensor_specs import GnssNoiseSpec
from sitl_sim.errors import (
    STREAM_IDS,
    AhrsModel,
    ClockModel,
    GaussMarkov,
    OrbitErrorModel,
    stream,
)


def _gm_estimates(x: np.ndarray, dt: float) -> tuple[float, float]:
    """(sigma, tau) of a zero-mean AR(1) sample (K, channels) by lag-1 regression."""
    sigma = float(np.sqrt(np.mean(x * x)))
    a = float(np.sum(x[1:] * x[:-1]) / np.sum(x[:-1] * x[:-1]))
    return sigma, -dt / np.log(a)


@pytest.mark.parametrize(("sigma", "tau", "dt"), [(8.0, 120.0, 1.0), (5e-4, 300.0, 10.0)])
def test_gauss_markov_sigma_and_tau_within_10_percent(sigma, tau, dt):
    gm = GaussMarkov(sigma, tau, dt)
    w = np.random.default_rng(7).standard_normal((3000, 200))
    x = gm.sequence(w)
    s_hat, tau_hat = _gm_estimates(x, dt)
    assert s_hat == pytest.approx(sigma, rel=0.10)
    assert tau_hat == pytest.approx(tau, rel=0.10)


def test_gauss_markov_sequence_equals_stepwise_and_is_chunk_invariant():
    gm = GaussMarkov(2.0, 30.0, 1.0)
    w = np.random.default_rng(1).standard_normal((500, 4))
    x = gm.sequence(w)
    ref = np.empty_like(w)
    ref[0] = gm.start(w[0])
    for k in range(1, len(w)):
        ref[k] = gm.step(ref[k - 1], w[k])
    np.testing.assert_allclose(x, ref, rtol=1e-12, atol=1e-12)
    x2 = np.concatenate((gm.sequence(w[:123]), gm.sequence(w[123:], gm.sequence(w[:123])[-1])))
    np.testing.assert_allclose(x2, x, rtol=1e-12, atol=1e-12)


def test_gauss_markov_restart_draws_fresh_stationary_value():
    gm = GaussMarkov(3.0, 100.0, 1.0)
    x = gm.step(np.array([10.0, 10.0]), np.array([0.5, 0.5]), restart=np.array([True, False]))
    assert x[0] == pytest.approx(1.5)
    assert x[1] == pytest.approx(gm.a * 10.0 + gm.q * 0.5)


def test_clock_random_walk_drift_psd_and_bias_increments():
    q_b, q_d, dt = 0.009, 0.0355, 1.0
    cm = ClockModel(q_b, q_d, dt)
    w = np.random.default_rng(3).standard_normal((40000, 2))
    x = cm.sequence(np.array([100.0, 2.0]), w)
    dd = np.diff(np.concatenate(([2.0], x[:, 1])))
    assert np.var(dd) / dt == pytest.approx(q_d, rel=0.10)
    # bias increment minus the previous drift: variance q_b dt + q_d dt^3 / 3
    drift_prev = np.concatenate(([2.0], x[:-1, 1]))
    db = np.diff(np.concatenate(([100.0], x[:, 0]))) - drift_prev * dt
    assert np.var(db) == pytest.approx(q_b * dt + q_d * dt**3 / 3, rel=0.10)
    # the exact discrete covariance: cross term q_d dt^2 / 2
    assert np.mean(db * dd) == pytest.approx(q_d * dt**2 / 2, rel=0.15)


def test_orbit_and_clock_error_rms_per_axis_over_a_day_and_rate():
    """Each satellite's radial/along/cross orbit error and its clock error have the spec's
    RMS over a sidereal day (the periods are the day and its halves), to 5 %."""
    ids = [f"G{i:02d}" for i in range(1, 25)]
    spec = GnssNoiseSpec()
    m = OrbitErrorModel(ids, spec.orbit_error_rac_m, stream(0, "orbit"), spec.sat_clock_error_m)
    t = 1.33e9 + np.arange(0.0, 86164.0, 60.0)
    idx = np.broadcast_to(np.arange(len(ids)), (len(t), len(ids)))
    tt = np.broadcast_to(t[:, None], idx.shape)
    e, de = m.rac(tt, idx)  # (T, S, 3)
    rms = np.sqrt(np.mean(e * e, axis=0))  # (S, 3): per satellite and axis
    for j, sigma in enumerate(spec.orbit_error_rac_m):
        np.testing.assert_allclose(rms[:, j], sigma, rtol=0, atol=0.05 * sigma)
    clk = m.clock(tt, idx)
    np.testing.assert_allclose(np.sqrt(np.mean(clk * clk, axis=0)), 0.5, rtol=0, atol=0.05 * 0.5)
    # independent satellites, axes and clock (not one shared pattern)
    assert np.std(e[0, :, 1]) > 0.3 and abs(np.corrcoef(e[:, 0, 1], clk[:, 0])[0, 1]) < 0.9
    h = 1.0  # periods are >= 6 h; t ~ 1e9 s leaves too few digits for a smaller step
    e1, _ = m.rac(t[:50] + h, np.zeros(50, dtype=int))
    e0, _ = m.rac(t[:50] - h, np.zeros(50, dtype=int))
    np.testing.assert_allclose((e1 - e0) / (2 * h), de[:50, 0], rtol=0, atol=1e-8)
    # ECEF rotation preserves the magnitude
    pos = np.tile([2.0e7, 1.0e7, 1.2e7], (len(t), 1))
    vel = np.tile([-1000.0, 2500.0, 800.0], (len(t), 1))
    pe, _ = m.ecef(t, np.zeros(len(t), dtype=int), pos, vel)
    np.testing.assert_allclose(
        np.linalg.norm(pe, axis=1), np.linalg.norm(e[:, 0], axis=1), rtol=0, atol=1e-12
    )
    # a scalar sigma is every axis's; no clock sigma: no clock error
    m1 = OrbitErrorModel(ids, 1.5, stream(0, "orbit"))
    assert np.all(m1.clock(t[:5], np.zeros(5, dtype=int)) == 0.0)
    rms1 = np.sqrt(np.mean(m1.rac(t, np.zeros(len(t), dtype=int))[0] ** 2, axis=0))
    np.testing.assert_allclose(rms1, 1.5, rtol=0, atol=0.075)


def _ground_user_los_errors(seed: int, spec: GnssNoiseSpec) -> tuple[np.ndarray, np.ndarray]:
    """Orbit-only and orbit+clock line-of-sight errors of the nominal GPS constellation over
    a sidereal day (every 5 min) seen from a 15 x 30 deg grid of ground sites (elevation > 0),
    with each site's cos(latitude) area weight."""
    src = nominal_for("gps")
    ids = src.sat_ids
    m = OrbitErrorModel(ids, spec.orbit_error_rac_m, stream(seed, "orbit"), spec.sat_clock_error_m)
    t = 1.33e9 + np.arange(0.0, 86164.0, 300.0)
    T, S = len(t), len(ids)
    st = src.states_at(np.repeat(t, S), ids * T)
    pos, vel = st.pos_ecef_m.reshape(T, S, 3), st.vel_ecef_mps.reshape(T, S, 3)
    idx = np.broadcast_to(np.arange(S), (T, S))
    tt = np.broadcast_to(t[:, None], (T, S))
    pe, _ = m.ecef(tt, idx, pos, vel)
    clk = m.clock(tt, idx)
    orbit, total, weight = [], [], []
    for lat in np.radians(np.arange(-75.0, 76.0, 15.0)):
        for lon in np.radians(np.arange(-180.0, 180.0, 30.0)):
            rx = frames.lla2ecef(lat, lon, 0.0)
            d = pos - rx
            u = d / np.linalg.norm(d, axis=-1, keepdims=True)
            vis = u @ (rx / np.linalg.norm(rx)) > 0.0
            los = -np.sum(u * pe, axis=-1)[vis]  # broadcast range minus true range
            orbit.append(los)
            total.append(los + clk[vis])
            weight.append(np.full(los.size, np.cos(lat)))
    w = np.concatenate(weight)
    return np.concatenate(orbit), np.concatenate(total), w


def test_ground_users_see_the_stated_sisre():
    """Projected onto the lines of sight of users all over the Earth, the simulated orbit
    error is Montenbruck et al.'s ``sqrt(w_R^2 R^2 + w_AC^2 (A^2 + C^2))`` (GPS weights
    0.98 and 1/7) to 2 % for each seed, and with the clock ``GnssNoiseSpec.sisre_m`` to 3 %
    over four seeds (one seed's day correlates radial and clock errors at random by a few
    per cent: they share periods)."""
    spec = GnssNoiseSpec()
    r, a, c = spec.orbit_error_rac_m
    orbit_los = np.sqrt((0.98 * r) ** 2 + (a * a + c * c) / 49.0)
    ms = []
    for seed in range(4):
        orbit, total, w = _ground_user_los_errors(seed, spec)
        assert np.sqrt(np.average(orbit**2, weights=w)) == pytest.approx(orbit_los, rel=0.02)
        ms.append(np.average(total**2, weights=w))
    assert np.sqrt(np.mean(ms)) == pytest.approx(spec.sisre_m, rel=0.03)


def test_ahrs_errors_over_many_runs():
    """The AHRS error is a per-run constant with the stated sigmas (tilt, tilt, heading)
    plus a white jitter of a tenth of them, over 2000 seeds."""
    tilt, heading = np.radians(0.5), np.radians(2.0)
    sigma = np.array([tilt, tilt, heading])
    n_seeds, n_rep = 2000, 50
    bias = np.empty((n_seeds, 3))
    jitter = np.empty((n_seeds, n_rep, 3))
    for s in range(n_seeds):
        m = AhrsModel(tilt, heading, s)
        e = np.concatenate((m.errors(20), m.errors(30)))  # drawn in two calls: one stream
        bias[s] = m.bias_rad
        jitter[s] = e - m.bias_rad
    # the constant: zero mean, the stated sigma per axis (5 %: 2000 samples, 1.6 % sd)
    assert np.all(np.abs(np.mean(bias, axis=0)) < 4 * sigma / np.sqrt(n_seeds))
    np.testing.assert_allclose(np.std(bias, axis=0), sigma, rtol=0.05, atol=0)
    # the jitter: a tenth of it, white (no lag-1 correlation), independent of the constant
    np.testing.assert_allclose(np.std(jitter, axis=(0, 1)), 0.1 * sigma, rtol=0.02, atol=0)
    lag1 = np.mean(jitter[:, 1:] * jitter[:, :-1], axis=(0, 1)) / np.var(jitter, axis=(0, 1))
    np.testing.assert_allclose(lag1, 0.0, rtol=0, atol=0.02)
    # per-run mean of the reports recovers the constant (to the jitter's sd / sqrt(50))
    assert np.all(np.abs(np.mean(jitter, axis=1)) < 5 * 0.1 * sigma / np.sqrt(n_rep))
    # seeded: the same seed gives the same constant, another seed another
    np.testing.assert_array_equal(AhrsModel(tilt, heading, 3).bias_rad, bias[3])
    assert not np.allclose(bias[3], bias[4])
    # reports wrap the yaw into [-pi, pi)
    m = AhrsModel(tilt, heading, 1)
    rep = m.report(np.array([[0.0, 0.0, np.pi - m.bias_rad[2]]] * 400))  # jitter about pi
    assert np.all((rep[:, 2] >= -np.pi) & (rep[:, 2] < np.pi))
    assert np.any(rep[:, 2] < 0.0) and np.any(rep[:, 2] > 3.0)  # both sides of the cut


def test_streams_are_independent_and_stable():
    a = stream(5, "gnss", 0, 1).standard_normal(4)
    b = stream(5, "gnss", 0, 2).standard_normal(4)
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(a, stream(5, "gnss", 0, 1).standard_normal(4))
    assert not np.allclose(a, stream(6, "gnss", 0, 1).standard_normal(4))
    # the registry only grows: these ids are baked into stored data sets
    assert STREAM_IDS["scenario"] == 0 and STREAM_IDS["gnss"] == 2 and STREAM_IDS["ahrs"] == 7
