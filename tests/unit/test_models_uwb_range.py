"""UWB range model: Jacobian, second-order terms, radio bias, the anchor's fix sensitivity."""

import math

import numpy as np
import pytest

from coopnav_mav.core import frames
from coopnav_mav.core.models import uwb_range
from coopnav_mav.core.orbits import NominalConstellation, transmit_states
from coopnav_mav.core.sensor_specs import UwbSpec
from coopnav_mav.core.spp import spp_batch

LAT, LON = math.radians(39.63), math.radians(-79.95)
FRAME = frames.LocalFrame(LAT, LON, 300.0)
R = frames.R_enu2ecef(LAT, LON)
ANCHOR = FRAME.enu2ecef([80.0, -20.0, 0.5])
UAV = FRAME.enu2ecef([3.0, 4.0, 30.0])


def test_jacobian_matches_finite_differences():
    # the anchor's error as a linear map of states: true anchor = a - M x_a
    M = np.column_stack((R @ np.array([1.0, 0.0, 0.0]), R @ np.array([0.0, 0.5, 0.2])))
    xa = np.array([0.3, -0.2])

    def f(x):
        d = uwb_range.relative_ecef(x[:3], ANCHOR, M, x[3:])
        return float(np.linalg.norm(d)) + 0.061

    x = np.concatenate((UAV, xa))
    num = np.array([(f(x + 0.05 * e) - f(x - 0.05 * e)) / 0.1 for e in np.eye(5)])
    d = uwb_range.relative_ecef(UAV, ANCHOR, M, xa)
    d_pos, d_anchor = uwb_range.jacobian(d / np.linalg.norm(d), M)
    np.testing.assert_allclose(np.r_[d_pos, d_anchor], num, rtol=0, atol=1e-6)
    # Eq. 9: position partials only, a unit vector from the anchor to the UAV
    assert np.linalg.norm(d_pos) == pytest.approx(1.0)
    assert d_pos @ (UAV - ANCHOR) > 0


def test_predict_is_the_distance_plus_bias():
    rng_m, _ = uwb_range.predict(UAV, ANCHOR, bias_m=0.061)
    assert rng_m == pytest.approx(np.linalg.norm(UAV - ANCHOR) + 0.061, abs=1e-9)


def test_curvature_terms_match_monte_carlo():
    rng = np.random.default_rng(7)
    P = np.diag([4.0, 9.0, 16.0])
    d0 = UAV - ANCHOR
    rho = float(np.linalg.norm(d0))
    u = d0 / rho
    Pe = R @ P @ R.T
    samples = rng.multivariate_normal(np.zeros(3), Pe, size=400_000)
    r = np.linalg.norm(d0 + samples, axis=1)
    lin = rho + samples @ u
    b2, v2 = uwb_range.curvature(u, rho, Pe)
    assert np.mean(r - lin) == pytest.approx(b2, rel=0.05)
    assert np.var(r) == pytest.approx(u @ Pe @ u + v2, rel=0.02)
    along, perp = uwb_range.split_variance(u, Pe)
    assert along == pytest.approx(u @ Pe @ u) and perp <= np.trace(Pe) - along + 1e-9


def test_radio_bias_and_noise():
    spec = UwbSpec()
    assert uwb_range.bias(spec, 0.0) == (spec.los_bias_m, 0.0)
    assert uwb_range.bias(spec, 1.0) == (spec.nlos_bias_m, 0.0)
    b, v = uwb_range.bias(spec, 0.5)  # the mixture's mean and spread
    assert b == pytest.approx(0.0305, abs=1e-12) and v == pytest.approx(0.0305**2)
    assert uwb_range.noise(spec, 0.01) == pytest.approx(0.05**2)  # the filter's 5 cm
    assert uwb_range.noise(spec, 0.2) == pytest.approx(0.04)  # or the radio's, if worse
    var_enu = uwb_range.anchor_var_enu(2.0, 3.0)
    np.testing.assert_allclose(var_enu, [2.0, 2.0, 9.0])
    u = R @ np.array([0.0, 0.0, 1.0])  # straight up: only the vertical accuracy counts
    assert uwb_range.noise(spec, 0.0, u, R, var_enu) == pytest.approx(0.0025 + 9.0)


def test_nlos_probability_is_bayes_on_the_first_paths_deficit():
    """``D = RX - FP`` against the two Gaussians of the spec, in closed form; no powers: the
    prior; the innovation's update the two biases' likelihoods."""
    from scipy.stats import norm

    spec = UwbSpec()
    assert uwb_range.nlos_probability(spec, math.nan, -90.0) == spec.nlos_prior
    n = math.sqrt(2.0) * spec.power_noise_db
    for d in (0.0, 4.0, 6.0, 8.0, 15.0):
        f_l = norm.pdf(d, spec.fp_deficit_los_db, math.hypot(spec.fp_deficit_los_sigma_db, n))
        f_n = norm.pdf(d, spec.fp_deficit_nlos_db, math.hypot(spec.fp_deficit_nlos_sigma_db, n))
        p = spec.nlos_prior
        want = p * f_n / (p * f_n + (1 - p) * f_l)
        got = uwb_range.nlos_probability(spec, -90.0, -90.0 - d)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-300)
    assert uwb_range.nlos_probability(spec, -90.0, -92.0) < 0.01
    assert uwb_range.nlos_probability(spec, -90.0, -101.0) > 0.99
    s2 = 0.05**2
    y = spec.nlos_bias_m  # an innovation at the NLOS bias
    f_l, f_n = norm.pdf(y, spec.los_bias_m, 0.05), norm.pdf(y, spec.nlos_bias_m, 0.05)
    want = 0.5 * f_n / (0.5 * f_n + 0.5 * f_l)
    assert uwb_range.nlos_posterior(spec, 0.5, y, s2) == pytest.approx(want, rel=1e-9)
    assert uwb_range.predict(UAV, ANCHOR)[0] == pytest.approx(np.linalg.norm(UAV - ANCHOR))


def test_anchor_sensitivity_is_the_spp_response():
    src = NominalConstellation(("G",))
    t = 2200 * 604800.0 + 100000.0
    st0 = src.states(t)
    az, el, _ = frames.azel(st0.pos_ecef_m, ANCHOR)
    ids = tuple(s for s, e in zip(st0.sat_ids, el, strict=True) if e > math.radians(15))
    st, tau = transmit_states(src, ANCHOR, t, ids)
    n = len(ids)
    from coopnav_mav.core.models import pseudorange

    geom = pseudorange.geometry(st.pos_ecef_m, ANCHOR)
    pr0 = geom.range_m + 100.0 + geom.tropo_model_m  # exact pseudoranges, 100 m clock
    eps = np.random.default_rng(1).normal(0, 2.0, n)
    fix0 = spp_batch(pr0[None], st.pos_ecef_m[None], np.zeros((1, n)), init_pos_ecef_m=ANCHOR)
    fix1 = spp_batch(
        (pr0 + eps)[None], st.pos_ecef_m[None], np.zeros((1, n)), init_pos_ecef_m=ANCHOR
    )
    K, m, el = uwb_range.anchor_sensitivity(st.pos_ecef_m, ANCHOR)
    assert K.shape == (3, n) and m.shape == (n,) and el.shape == (n,)
    assert np.all(el > math.radians(15))
    # linear to 0.2 %: the fix also re-evaluates troposphere and lines of sight at its new point
    np.testing.assert_allclose(fix1.pos_ecef_m[0] - fix0.pos_ecef_m[0], K @ eps, rtol=0, atol=1e-2)
    with pytest.raises(ValueError):
        uwb_range.anchor_sensitivity(st.pos_ecef_m[:3], ANCHOR)
