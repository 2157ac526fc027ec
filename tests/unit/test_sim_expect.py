"""The GNSS-only expectation formula (sitl_sim/expect.py): its pieces in closed form, the
multipath-averaging law it rests on, and the sky statistics it is evaluated on."""

import math

import numpy as np
import pytest
from scipy import integrate

from coopnav_mav.core import dop, frames
from coopnav_mav.core.sensor_specs import GnssNoiseSpec
from sitl_sim import expect
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate


def test_ou_mean_estimate_variance_is_sigma2_over_1_plus_t_over_2tau():
    """The law behind the formula: the best linear unbiased estimate of a constant in
    first-order Gauss-Markov noise (sigma, tau) from T s of 1 Hz samples has variance
    ``sigma^2 / (1 + T / (2 tau))`` (continuous-time limit, to 1 % at 1 Hz for tau >= 30 s)."""
    for tau, T in ((120.0, 300.0), (120.0, 60.0), (30.0, 300.0), (120.0, 1200.0)):
        t = np.arange(int(T) + 1, dtype=float)
        cov = np.exp(-np.abs(t[:, None] - t[None, :]) / tau)  # sigma = 1
        one = np.ones(len(t))
        var = 1.0 / (one @ np.linalg.solve(cov, one))
        assert var == pytest.approx(1.0 / (1.0 + T / (2.0 * tau)), rel=0.01), (tau, T)
    # white samples (tau -> 0) average as 1/n, the formula's code-noise term
    assert expect.ure_eff_m(GnssNoiseSpec(mp_sigma_m=0.0, orbit_error_rac_m=(0.0, 0.0, 0.0),
                                          sat_clock_error_m=0.0), 0.0, 300.0, 1.0) == (
        pytest.approx(0.5 * math.sqrt(math.log1p(300.0) / 300.0), rel=1e-12)
    )  # fmt: skip


def test_run_average_is_the_integral_of_the_instantaneous_variance():
    for x in (0.5, 2.5, 10.0, 40.0):
        num, _ = integrate.quad(lambda u: 1.0 / (1.0 + u / 2.0), 0.0, x)
        assert expect.run_average_gm(x) == pytest.approx(num / x, rel=1e-10)
    assert expect.run_average_gm(0.0) == 1.0
    assert expect.run_average_gm(2.5) == pytest.approx(0.8 * math.log(2.25), rel=1e-12)
    # more correlation times average more; always above the end-of-run value
    xs = np.array([0.1, 1.0, 2.5, 10.0, 100.0])
    f = np.array([expect.run_average_gm(x) for x in xs])
    assert np.all(np.diff(f) < 0) and np.all(f > 1.0 / (1.0 + xs / 2.0))


def test_expected_rms_closed_form():
    """The canyon's numbers: SISRE 0.613 m, 8 m cos(45.8 deg) multipath, 2.5 correlation
    times, 0.5 m code over 300 epochs, PDOP_rms 4.29 -> 19.45 m."""
    spec = GnssNoiseSpec()
    el = math.radians(45.8)
    ure2 = (
        spec.sisre_m**2
        + (8.0 * math.cos(el)) ** 2 * 0.8 * math.log(2.25)
        + 0.25 * math.log(301.0) / 300.0
    )
    assert expect.ure_eff_m(spec, el, 300.0, 1.0) == pytest.approx(math.sqrt(ure2), rel=1e-12)
    got = expect.expected_rms_3d_m(spec, 4.29, el, 300.0, 1.0)
    assert got == pytest.approx(4.29 * math.sqrt(ure2), rel=1e-12)
    assert got == pytest.approx(19.45, abs=0.01)
    # the elevation model enters: without cos-el the same sky is worse
    flat = GnssNoiseSpec(mp_el_model="none")
    assert expect.expected_rms_3d_m(flat, 4.29, el, 300.0, 1.0) > 1.3 * got


def test_epoch_pdop_is_the_dop_modules_per_epoch():
    sc = load_scenario("building", seed=2, duration_s=40.0)
    d = generate(sc, 2, 40.0)
    p = expect.epoch_pdop(d)
    g = d.section("gnss.uav")
    st = g["start"]
    assert p.shape == (40,)
    for k in range(40):
        az, el = g["az_rad"][st[k] : st[k + 1]], g["el_rad"][st[k] : st[k + 1]]
        ref = dop.dops_from_los(frames.enu_from_azel(az, el)).pdop if len(az) >= 4 else np.inf
        if np.isfinite(ref):
            assert p[k] == pytest.approx(ref, rel=1e-9)
        else:
            assert p[k] == np.inf
    assert expect.usable(d, 10.0) == (np.median(p) <= 10.0)
    pd, el_med = expect.sky_statistics([d])
    assert pd == pytest.approx(np.sqrt(np.mean(p[np.isfinite(p)] ** 2)))
    assert el_med == pytest.approx(np.median(g["el_rad"]))


def test_a_run_without_four_satellites_is_not_usable():
    # a 70 deg mask everywhere: GPS alone never has four satellites above it
    sc = load_scenario("open-sky", seed=0, duration_s=5.0, site__el_min_deg=70.0)
    d = generate(sc, 0, 5.0)
    assert np.all(np.isinf(expect.epoch_pdop(d))) and not expect.usable(d, 10.0)
