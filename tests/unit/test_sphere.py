"""The range's sphere applied to a Gaussian (coopnav_mav.core.nav.sphere): against brute-force
importance sampling, against the linear answer where the sphere is flat, and the state's
conditioning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopnav_mav.core.nav import sphere

UP = np.array([0.0, 0.0, 1.0])


def joint(P_dd: np.ndarray, range_sigma_m: float, u: np.ndarray) -> np.ndarray:
    """``S`` of ``z = (e_d, dc)`` after a free track's ranges: ``u . e_d + dc`` known to the
    range's sigma, ``dc`` otherwise free (what the running filter holds)."""
    S = np.zeros((4, 4))
    S[:3, :3] = P_dd
    # dc = -u . e_d + eta, eta ~ N(0, range_sigma^2) independent of e_d
    S[:3, 3] = -P_dd @ u
    S[3, :3] = S[:3, 3]
    S[3, 3] = u @ P_dd @ u + range_sigma_m**2
    return S


def brute_force(d_hat, c_bar, S, u, n=2_000_000, seed=0, up=None, below_m=0.0, pen=0.0):
    """Moments of e_d under N(0, S) restricted to the sphere, by importance sampling of the
    prior of e_d weighted by the conditional density of dc at the identity's value."""
    rng = np.random.default_rng(seed)
    S_dd, S_dc, S_cc = S[:3, :3], S[:3, 3], S[3, 3]
    K = np.linalg.solve(S_dd, S_dc)
    s2 = S_cc - S_dc @ K
    E = rng.multivariate_normal(np.zeros(3), S_dd, size=n)
    D = d_hat + E
    g = np.linalg.norm(D, axis=1) - D @ u - c_bar
    lw = -0.5 * (g - E @ K) ** 2 / s2
    if up is not None and pen > 0:
        lw[D @ up < -below_m] -= 0.5 * pen
    w = np.exp(lw - lw.max())
    w /= w.sum()
    m = w @ E
    C = (E - m).T @ ((E - m) * w[:, None])
    return m, C, 1.0 / float(np.sum(w * w))


def case(sig_enu, truth_off_m, range_sigma_m=0.3, rho_m=110.0, el_deg=12.0, shear=True):
    """A prior of the relative position whose mean lies ``truth_off_m`` (ENU) from a true
    relative vector at ``rho_m`` and elevation ``el_deg``; the free track's curvature
    estimate from one exact range."""
    el = math.radians(el_deg)
    d_true = rho_m * np.array([math.cos(el), 0.0, math.sin(el)])
    d_hat = d_true - np.asarray(truth_off_m, dtype=float)
    u = d_hat / np.linalg.norm(d_hat)
    A = np.array([[1.0, 0.3, 0.1], [0.0, 1.0, 0.4], [0.0, 0.0, 1.0]]) if shear else np.eye(3)
    P_dd = A @ np.diag(np.asarray(sig_enu, float) ** 2) @ A.T
    c_bar = float(np.linalg.norm(d_true)) - float(u @ d_hat)  # y - u . d_hat
    return d_hat, c_bar, joint(P_dd, range_sigma_m, u), u


def agrees_with_sampling(d_hat, c_bar, S, u, min_ess: float, atol_m: float) -> np.ndarray:
    """The quadrature's mean and sigmas of ``e_d`` against importance sampling's (metres,
    absolute); returns the quadrature's mean of ``z``."""
    mu, Sig = sphere.moments(d_hat, c_bar, S, u)
    m_bf, C_bf, ess = brute_force(d_hat, c_bar, S, u)
    assert ess > min_ess
    np.testing.assert_allclose(mu[:3], m_bf, rtol=0, atol=atol_m)
    np.testing.assert_allclose(np.sqrt(np.diag(Sig[:3, :3])), np.sqrt(np.diag(C_bf)),
                               rtol=0, atol=atol_m)  # fmt: skip
    return mu


@pytest.mark.parametrize(
    "sig_enu, off",
    [
        ((4.0, 12.0, 18.0), (3.0, -15.0, 25.0)),  # the building: a wide cross-range prior
        ((2.0, 3.0, 5.0), (1.0, 2.0, -4.0)),  # a good GNSS solution: nearly linear
    ],
)
def test_moments_agree_with_importance_sampling(sig_enu, off):
    d_hat, c_bar, S, u = case(sig_enu, off)
    mu = agrees_with_sampling(d_hat, c_bar, S, u, min_ess=5000, atol_m=0.15)
    # the curvature's posterior is the identity's value at the posterior points: >= 0
    assert c_bar + mu[3] >= 0.0


def test_a_wide_prior_uses_the_whole_sphere_and_still_agrees():
    """Three satellites' worth of uncertainty (sigma 60-90 m at 110 m): the Fibonacci
    lattice of the whole sphere."""
    d_hat, c_bar, S, u = case((30.0, 90.0, 60.0), (20.0, -40.0, 30.0), range_sigma_m=0.5)
    n, _ = sphere.directions(d_hat, S[:3, :3])
    assert len(n) == sphere.FIBONACCI_N
    agrees_with_sampling(d_hat, c_bar, S, u, min_ess=2000, atol_m=2.0)


def test_a_prior_through_the_anchor_covers_both_sides_of_the_sphere():
    """Three satellites leave a ridge, here along the line of sight and 120 m long at 110 m:
    it cuts the sphere on both sides of the anchor.  However narrow the prior across the
    line of sight, the quadrature takes the whole sphere (a local grid about ``d_hat``
    would see one root only) and its moments agree with the sampled posterior's."""
    el = math.radians(12.0)
    d_hat = 110.0 * np.array([math.cos(el), 0.0, math.sin(el)])
    u = d_hat / np.linalg.norm(d_hat)
    P_dd = 120.0**2 * np.outer(u, u) + 4.0**2 * (np.eye(3) - np.outer(u, u))
    S = joint(P_dd, 0.3, u)
    c_bar = 0.0  # the range says 110 m: both d_hat and -d_hat are on the sphere
    n, _ = sphere.directions(d_hat, S[:3, :3])
    assert len(n) == sphere.FIBONACCI_N
    mu, Sig = sphere.moments(d_hat, c_bar, S, u)
    m_bf, C_bf, ess = brute_force(d_hat, c_bar, S, u)
    assert ess > 1000
    np.testing.assert_allclose(mu[:3], m_bf, rtol=0, atol=3.0)
    np.testing.assert_allclose(np.sqrt(np.diag(Sig[:3, :3])), np.sqrt(np.diag(C_bf)), rtol=0,
                               atol=3.0)  # fmt: skip
    # both roots carry weight: the mean lies between them, the spread is the roots' distance
    assert abs(float(u @ mu[:3])) < 0.9 * 110.0 and math.sqrt(float(u @ Sig[:3, :3] @ u)) > 50.0


def test_a_flat_sphere_gives_the_linear_update():
    """With 5 cm of uncertainty at 110 m the sphere is its tangent plane over the prior:
    the answer is the Gaussian conditioned on the linearised identity ``dc - (u_hat - u) .
    e = g(d_hat) - c_bar`` (``u_hat = d_hat / |d_hat|``)."""
    d_hat, c_bar, S, u = case((0.05, 0.05, 0.05), (0.02, -0.03, 0.04), range_sigma_m=0.01)
    u = u + np.array([0.0, 0.002, -0.001])  # the track's line of sight, not quite d_hat's
    u /= np.linalg.norm(u)
    mu, Sig = sphere.moments(d_hat, c_bar, S, u)
    u_hat = d_hat / np.linalg.norm(d_hat)
    h = np.append(-(u_hat - u), 1.0)
    g0 = float(np.linalg.norm(d_hat) - u @ d_hat) - c_bar
    Sh = S @ h
    mu_lin = Sh * g0 / float(h @ Sh)
    Sig_lin = S - np.outer(Sh, Sh) / float(h @ Sh)
    np.testing.assert_allclose(mu, mu_lin, rtol=0, atol=2e-4)
    np.testing.assert_allclose(Sig, Sig_lin, rtol=0, atol=2e-5)


def test_the_below_ground_prior_favours_the_upper_root():
    """A prior symmetric about the anchor's horizontal plane (a level line of sight, the
    height unknown): the penalty moves the mean up, as the sampled posterior does."""
    d_hat, c_bar, S, u = case((3.0, 3.0, 30.0), (0.0, 0.0, 0.0), el_deg=0.0, shear=False)
    mu0, _ = sphere.moments(d_hat, c_bar, S, u)
    mu, _ = sphere.moments(d_hat, c_bar, S, u, UP, 5.0, 6.0)
    m_bf, _, _ = brute_force(d_hat, c_bar, S, u, up=UP, below_m=5.0, pen=6.0)
    assert abs(mu0[2]) < 1.0 < mu[2]
    np.testing.assert_allclose(mu[:3], m_bf, rtol=0, atol=0.5)


def test_no_direction_reaches_a_degenerate_sphere():
    d_hat, c_bar, S, u = case((2.0, 2.0, 2.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        sphere.moments(d_hat, c_bar - 1e4, S, u)  # |d| = u . d + c < 0 everywhere


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    st.lists(st.floats(0.5, 30.0), min_size=3, max_size=3),
    st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3),
)
def test_conditioning_keeps_a_covariance_and_is_exact_on_z(sig, off):
    """(Not that the along-range variance falls: a sphere deep in the prior's tail can widen
    it, as an exact non-Gaussian update may.)"""
    d_hat, c_bar, S, u = case(sig, off)
    mu, Sig = sphere.moments(d_hat, c_bar, S, u)
    assert np.all(np.linalg.eigvalsh(Sig) > -1e-9)
    # the whole state: here the relative position, the curvature and one more state
    n = 5
    Hz = np.zeros((4, n))
    Hz[:, :4] = np.eye(4)
    P = np.zeros((n, n))
    P[:4, :4] = S
    P[4, :4] = 0.5 * S[0]
    P[:4, 4] = P[4, :4]
    P[4, 4] = 0.25 * S[0, 0] + 1.0
    dx, Pn = sphere.condition(P, Hz, S, mu, Sig)
    np.testing.assert_allclose(dx[:4], mu, rtol=0, atol=1e-9)
    np.testing.assert_allclose(Pn[:4, :4], Sig, rtol=0, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(Pn) > -1e-9)
