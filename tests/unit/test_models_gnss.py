"""Pseudorange and carrier-phase models: finite-difference Jacobians, cross-checks."""

import math

import numpy as np
import pytest

from coopnav_mav.core import frames
from coopnav_mav.core.atmosphere import tropo_slant_m
from coopnav_mav.core.models import carrier, pseudorange
from coopnav_mav.core.orbits import NominalConstellation, geometric_range_m, transmit_states

RX = frames.lla2ecef(math.radians(39.63), math.radians(-79.95), 330.0)
T = 2200 * 604800.0 + 302400.0


@pytest.fixture(scope="module")
def sats():
    src = NominalConstellation(("G",))
    st0 = src.states(T)
    az, el, _ = frames.azel(st0.pos_ecef_m, RX)
    ids = tuple(s for s, e in zip(st0.sat_ids, el, strict=True) if e > math.radians(10))
    st, _ = transmit_states(src, RX, T, ids)
    return st.pos_ecef_m


def _stack(x):
    return x[:3], x[3], x[4], x[5:]


def code_fn(sat_pos, satclk):
    def f(x):
        r, cb, tz, b = _stack(x)
        return pseudorange.predict(pseudorange.geometry(sat_pos, r), satclk, cb, tz, b)

    return f


def fd_jacobian(f, x, steps):
    cols = []
    for i, h in enumerate(steps):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.column_stack(cols)


def test_pseudorange_jacobian_matches_finite_differences(sats):
    n = len(sats)
    satclk = np.linspace(-30.0, 30.0, n)
    x = np.concatenate((RX, [1234.5, 0.05], np.linspace(-2, 2, n)))
    steps = np.r_[[1.0] * 3, [0.1, 0.01], [0.1] * n]
    num = fd_jacobian(code_fn(sats, satclk), x, steps)
    geom = pseudorange.geometry(sats, RX)
    ana = np.hstack((pseudorange.jacobian(geom), np.eye(n)))
    # tau(r) and m(el(r)) are left out of the analytic partials: < 1e-5 of them
    np.testing.assert_allclose(ana, num, atol=1e-5)


def test_carrier_jacobian_matches_finite_differences(sats):
    n = len(sats)
    satclk = np.zeros(n)

    def f(x):
        r, cb, tz, rest = _stack(x)
        amb, orb = rest[:n], rest[n:]
        geom = pseudorange.geometry(sats, r)
        return carrier.predict(geom, satclk, cb, tz, amb, orb)

    x = np.concatenate((RX, [-50.0, 0.1], np.linspace(-1e3, 1e3, n), np.linspace(-1, 1, n)))
    steps = np.r_[[1.0] * 3, [0.1, 0.01], [0.1] * (2 * n)]
    num = fd_jacobian(f, x, steps)
    geom = pseudorange.geometry(sats, RX)
    ana = np.hstack((carrier.jacobian(geom), np.eye(n), np.eye(n)))
    np.testing.assert_allclose(ana, num, atol=1e-5)


def test_geometry_agrees_with_orbits_and_frames(sats):
    geom = pseudorange.geometry(sats, RX)
    np.testing.assert_allclose(geom.range_m, geometric_range_m(sats, RX), rtol=0, atol=1e-4)
    az, el, _ = frames.azel(sats, RX)  # no Sagnac there: directions agree to ~1e-6 rad
    np.testing.assert_allclose(geom.el_rad, el, atol=1e-5)
    np.testing.assert_allclose(np.cos(geom.az_rad - az), 1.0, atol=1e-9)
    lat, lon, h = frames.ecef2lla(RX)
    np.testing.assert_allclose(
        geom.tropo_model_m, tropo_slant_m(lat, h, geom.el_rad), rtol=0, atol=1e-12
    )


def test_code_and_phase_differ_by_the_ambiguity(sats):
    geom = pseudorange.geometry(sats, RX)
    n = len(sats)
    amb = np.arange(n) * 0.19
    code = pseudorange.predict(geom, np.zeros(n), 10.0, 0.02, 0.0)
    phase = carrier.predict(geom, np.zeros(n), 10.0, 0.02, amb)
    # 1e-8 m: a few float64 steps of a 2e7 m range (one step is 3.7e-9 m)
    np.testing.assert_allclose(phase - code, amb, rtol=0, atol=1e-8)
    # code-minus-carrier recovers it, less the code's own bias
    np.testing.assert_allclose(
        carrier.ambiguity_init(phase, code + 3.0, 3.0), amb, rtol=0, atol=1e-8
    )


def test_noise_models():
    el = np.radians([90.0, 30.0])
    np.testing.assert_allclose(pseudorange.noise(el, 0.5), [0.25, 0.25])
    np.testing.assert_allclose(pseudorange.noise(el, 0.5, el_weighting=True), [0.25, 1.0])
    np.testing.assert_allclose(pseudorange.noise(el, 0.5, white_extra_var_m2=64.0), [64.25] * 2)
    np.testing.assert_allclose(carrier.noise(0.003, 0.004, 2), [2.5e-5] * 2)


def test_time_difference_slip_detector():
    rng = np.random.default_rng(4)
    n = 7
    prev = rng.normal(0, 5, n)
    now = prev + 3.7 + rng.normal(0, 0.004, n)  # a clock jump common to all: no slip
    slip, _ = carrier.time_difference_slips(now, prev, np.full(n, 0.005))
    assert not slip.any()
    now[3] += 0.19  # one L1 cycle
    slip, d = carrier.time_difference_slips(now, prev, np.full(n, 0.005))
    assert list(np.flatnonzero(slip)) == [3] and d[3] == pytest.approx(0.19, abs=0.02)
    slip, _ = carrier.time_difference_slips(now[:2], prev[:2], np.full(2, 0.005))
    assert not slip.any()  # two satellites cannot tell which one slipped
