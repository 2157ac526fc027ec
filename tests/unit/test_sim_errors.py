"""Error processes: statistics recovered from long runs, and seed-stream independence."""

import numpy as np
import pytest

from sitl_sim.errors import STREAM_IDS, ClockModel, GaussMarkov, OrbitErrorModel, stream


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


def test_orbit_error_rms_and_rate():
    ids = [f"G{i:02d}" for i in range(1, 25)]
    m = OrbitErrorModel(ids, 1.5, stream(0, "orbit"))
    t = 1.33e9 + np.arange(0.0, 86164.0, 60.0)
    e, de = m.rac(t, np.zeros(len(t), dtype=int))
    rms = np.sqrt(np.mean(e * e, axis=0))
    np.testing.assert_allclose(rms, 1.5, rtol=0, atol=0.075)
    h = 1.0  # periods are >= 6 h; t ~ 1e9 s leaves too few digits for a smaller step
    e1, _ = m.rac(t[:50] + h, np.zeros(50, dtype=int))
    e0, _ = m.rac(t[:50] - h, np.zeros(50, dtype=int))
    np.testing.assert_allclose((e1 - e0) / (2 * h), de[:50], rtol=0, atol=1e-8)
    # ECEF rotation preserves the magnitude
    pos = np.tile([2.0e7, 1.0e7, 1.2e7], (len(t), 1))
    vel = np.tile([-1000.0, 2500.0, 800.0], (len(t), 1))
    pe, _ = m.ecef(t, np.zeros(len(t), dtype=int), pos, vel)
    np.testing.assert_allclose(
        np.linalg.norm(pe, axis=1), np.linalg.norm(e, axis=1), rtol=0, atol=1e-12
    )


def test_streams_are_independent_and_stable():
    a = stream(5, "gnss", 0, 1).standard_normal(4)
    b = stream(5, "gnss", 0, 2).standard_normal(4)
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(a, stream(5, "gnss", 0, 1).standard_normal(4))
    assert not np.allclose(a, stream(6, "gnss", 0, 1).standard_normal(4))
    # the registry only grows: these ids are baked into stored data sets
    assert STREAM_IDS["scenario"] == 0 and STREAM_IDS["gnss"] == 2
