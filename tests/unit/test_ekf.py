"""Gated Joseph update against filterpy, gating, the iterated update and state bookkeeping."""

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from coopnav_mav.core.ekf import (
    CHI2_1DOF_P999,
    ErrorState,
    iterated_scalar_update,
    joseph_update,
    scalar_update,
)
from coopnav_tools.benchcases.filter import update_inputs


def _spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T / n + np.eye(n)


def filterpy_update(P, H, y, r):
    n, m = H.shape[1], H.shape[0]
    ekf = ExtendedKalmanFilter(dim_x=n, dim_z=m)
    ekf.x = np.zeros((n, 1))
    ekf.P = P.copy()
    ekf.update(y.reshape(-1, 1), lambda x: H, lambda x: np.zeros((m, 1)), R=np.diag(r))
    return ekf.x.ravel(), ekf.P


def test_joseph_update_matches_filterpy():
    P, H, y, r, cols = update_inputs(3)
    x_ref, P_ref = filterpy_update(P, H, y, r)
    for c in (None, cols):
        res = joseph_update(P, H, y, r, gate=np.inf, cols=c)
        assert res.accepted.all()
        np.testing.assert_allclose(res.dx, x_ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.P, P_ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.P, res.P.T, atol=0)


def test_gate_rejects_an_outlier_and_equals_the_update_without_it():
    P, H, y, r, cols = update_inputs(5)
    res0 = joseph_update(P, H, y, r, gate=CHI2_1DOF_P999, cols=cols)
    assert res0.n_rejected == 0
    y_bad = y.copy()
    y_bad[4] += 50.0  # a 50 m pseudorange outlier
    res = joseph_update(P, H, y_bad, r, gate=CHI2_1DOF_P999, cols=cols)
    assert res.n_rejected == 1 and not res.accepted[4]
    s = np.einsum("ij,jk,ik->i", H, P, H) + r
    np.testing.assert_allclose(res.test_ratio, y_bad**2 / (s * CHI2_1DOF_P999), rtol=1e-12)
    keep = np.arange(len(y)) != 4
    x_ref, P_ref = filterpy_update(P, H[keep], y[keep], r[keep])
    np.testing.assert_allclose(res.dx, x_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.P, P_ref, rtol=1e-9, atol=1e-12)


def test_nan_innovation_is_rejected_and_all_rejected_is_a_no_op():
    rng = np.random.default_rng(1)
    P = _spd(rng, 6)
    H = rng.normal(size=(3, 6))
    y = np.array([0.1, np.nan, 0.2])
    res = joseph_update(P, H, y, np.full(3, 0.5))
    assert list(res.accepted) == [True, False, True]
    res = joseph_update(P, H, np.full(3, 1e3), np.full(3, 0.5))
    assert res.n_accepted == 0 and res.P is P and not res.dx.any()


def test_scalar_update_equals_batch_of_one():
    rng = np.random.default_rng(2)
    P = _spd(rng, 8)
    h = rng.normal(size=8)
    a = scalar_update(P, h, 0.7, 0.3)
    b = joseph_update(P, h[None, :], np.array([0.7]), np.array([0.3]))
    np.testing.assert_allclose(a.dx, b.dx, rtol=1e-12)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-10, atol=1e-13)
    assert a.test_ratio[0] == pytest.approx(b.test_ratio[0])


def test_iterated_update_is_the_ekf_for_a_linear_row_and_better_for_a_range():
    rng = np.random.default_rng(3)
    P = _spd(rng, 5)
    h = rng.normal(size=5)
    lin = iterated_scalar_update(P, lambda d: (float(h @ d), h), 1.3, 0.2)
    ekf = scalar_update(P, h, 1.3, 0.2)
    np.testing.assert_allclose(lin.dx, ekf.dx, rtol=1e-12)
    np.testing.assert_allclose(lin.P, ekf.P, rtol=1e-10)
    # a precise range of 100 m from the origin, prior at (100, 30) uncertain mostly along y
    # (sigma/range 0.1, the navigator's guard): the EKF's straight step leaves the circle by
    # 0.85 m, the iterations land on it
    x0 = np.array([100.0, 30.0])
    P2 = np.diag([1.0, 100.0])

    def row(d):
        p = x0 + d
        rho = float(np.linalg.norm(p))
        return rho, p / rho

    z = 100.0
    one = iterated_scalar_update(P2, row, z, 1e-4, np.inf, n_iter=1)
    it = iterated_scalar_update(P2, row, z, 1e-4, np.inf, n_iter=5)
    miss = lambda d: abs(np.linalg.norm(x0 + d) - z)  # noqa: E731
    assert miss(it.dx) < 1e-3 and miss(one.dx) > 0.5


def test_error_state_bookkeeping():
    es = ErrorState(np.diag([1.0, 2.0]), np.zeros(2))
    es.add([("G01", "amb"), ("G01", "mp")], np.array([5.0, 0.0]), np.array([900.0, 64.0]),
           np.array([np.inf, 120.0]), np.array([0.0, 8.0]))  # fmt: skip
    es.add(
        [("G02", "amb")], np.array([7.0]), np.array([900.0]), np.array([np.inf]), np.array([0.0])
    )
    assert es.n == 5 and es.index(("G02", "amb")) == 4
    es.P[0, 4] = es.P[4, 0] = 0.5
    es.remove([("G01", "amb"), ("G01", "mp")])
    assert es.n == 3 and es.index(("G02", "amb")) == 2 and ("G01", "mp") not in es
    assert es.P[0, 2] == 0.5 and es.x[2] == 7.0
    es.reset(("G02", "amb"), 1.0, 400.0)
    assert es.P[0, 2] == 0.0 and es.P[2, 2] == 400.0 and es.x[2] == 1.0
    with pytest.raises(KeyError):
        es.add([("G02", "amb")], np.zeros(1), np.ones(1), np.ones(1), np.ones(1))


def test_gauss_markov_and_random_walk_propagation():
    es = ErrorState(np.eye(1), np.zeros(1))
    es.add(["gm", "const", "rw"], np.array([2.0, 3.0, 0.0]), np.array([0.0, 4.0, 0.0]),
           np.array([100.0, np.inf, np.inf]), np.array([8.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.5]))  # fmt: skip
    P_before = es.P.copy()
    Pq = es.propagated(np.eye(1), np.zeros((1, 1)), 50.0)
    np.testing.assert_array_equal(es.P, P_before)  # propagated() does not touch the state
    for _ in range(10):
        es.propagate(np.eye(1), np.zeros((1, 1)), 5.0)
    a = np.exp(-50.0 / 100.0)
    assert es.P[1, 1] == pytest.approx(64.0 * (1 - a * a))  # GM from 0 toward sigma^2
    assert es.P[2, 2] == pytest.approx(4.0)  # constant
    assert es.P[3, 3] == pytest.approx(25.0)  # random walk q dt
    assert es.x[1] == pytest.approx(2.0 * a) and es.x[2] == 3.0  # GM nominal decays
    np.testing.assert_allclose(np.diag(Pq), np.diag(es.P), rtol=1e-12)
