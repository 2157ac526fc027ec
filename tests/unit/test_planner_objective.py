"""Planner objectives: PDOP, weighted PDOP and the covariance trace, against closed forms,
a naive per-candidate inverse and filterpy's Kalman update."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from coopnav_mav.core import dop, frames
from coopnav_mav.core.planner import (
    PlannerConfig,
    covariance_trace_after_range,
    make_objective,
)


def _random_G(rng: np.random.Generator, n: int = 6) -> np.ndarray:
    az = rng.uniform(0, 2 * np.pi, n)
    el = rng.uniform(np.radians(15), np.radians(85), n)
    return dop.geometry_matrix(frames.enu_from_azel(az, el))


def _cands(rng: np.random.Generator, m: int = 25) -> np.ndarray:
    c = rng.uniform(-60, 60, (m, 3))
    c[:, 2] = 0.0
    return c


UAV = np.array([3.0, -4.0, 30.0])


def _naive_pdop(G: np.ndarray, cands: np.ndarray, w: float) -> np.ndarray:
    out = []
    for c in cands:
        u = (UAV - c) / np.linalg.norm(UAV - c)
        Ga = np.vstack((G, np.r_[w * u, np.zeros(G.shape[1] - 3)]))
        out.append(np.sqrt(np.trace(np.linalg.inv(Ga.T @ Ga)[:3, :3])))
    return np.array(out)


def test_pdop_and_weighted_pdop_match_a_naive_inverse():
    rng = np.random.default_rng(1)
    G, cands = _random_G(rng), _cands(rng)
    pd = make_objective(PlannerConfig(objective="pdop"), G).evaluate(UAV, cands)
    np.testing.assert_allclose(pd, _naive_pdop(G, cands, 1.0), rtol=1e-9)
    cfg = PlannerConfig(objective="weighted-pdop", sigma_ure_m=4.0)
    wp = make_objective(cfg, G, sigma_uwb_m=0.1).evaluate(UAV, cands)
    np.testing.assert_allclose(wp, _naive_pdop(G, cands, 4.0 / 0.1), rtol=1e-8)
    # An explicit ratio overrides sigma_uwb / sigma_URE; ratio 1 is the paper's PDOP.
    one = make_objective(PlannerConfig(objective="weighted-pdop", uwb_sigma_ratio=1.0), G)
    np.testing.assert_allclose(one.evaluate(UAV, cands), pd, rtol=1e-12)


def test_covariance_update_matches_filterpy():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(3, 3))
    P = A @ A.T + 0.1 * np.eye(3)
    cands = _cands(rng, 6)
    h = dop.uwb_unit_vectors(UAV, cands)
    ours = covariance_trace_after_range(P, h, 0.05)
    for hi, val in zip(h, ours, strict=True):
        kf = KalmanFilter(dim_x=3, dim_z=1)
        kf.x = np.zeros(3)
        kf.P = P.copy()
        kf.H = hi[None, :]
        kf.R = np.array([[0.05**2]])
        kf.update(np.array([0.0]))
        assert val == pytest.approx(np.trace(kf.P), rel=1e-9)


def test_covariance_without_filter_P_is_the_gnss_only_marginal():
    """With P = sigma_URE^2 (G^T G)^-1_pos the rank-1 range update of the position block
    equals sigma_URE^2 times the weighted PDOP squared (the marginal of the joint update)."""
    rng = np.random.default_rng(3)
    G, cands = _random_G(rng), _cands(rng)
    cfg = PlannerConfig(objective="covariance", sigma_ure_m=6.0)
    no_p = make_objective(cfg, G, None, sigma_uwb_m=0.05)
    assert "GNSS-only" in no_p.note
    H, _ = dop.normal_inverse(G)
    with_p = make_objective(cfg, G, 36.0 * H[:3, :3], sigma_uwb_m=0.05)
    assert with_p.note == ""
    np.testing.assert_allclose(no_p.evaluate(UAV, cands), with_p.evaluate(UAV, cands), rtol=1e-8)
    wpd = make_objective(
        PlannerConfig(objective="weighted-pdop", sigma_ure_m=6.0), G, sigma_uwb_m=0.05
    ).evaluate(UAV, cands)
    np.testing.assert_allclose(no_p.evaluate(UAV, cands), 36.0 * wpd**2, rtol=1e-9)


def test_covariance_objective_falls_back_on_non_finite_P():
    rng = np.random.default_rng(4)
    G = _random_G(rng)
    P = np.full((3, 3), np.nan)
    obj = make_objective(PlannerConfig(objective="covariance"), G, P)
    assert obj.P_pos_enu_m2 is None and "non-finite" in obj.note
    assert np.all(np.isfinite(obj.evaluate(UAV, _cands(rng))))


def test_candidate_on_the_uav_is_infinite_and_bad_shapes_raise():
    rng = np.random.default_rng(5)
    G = _random_G(rng)
    for kind in ("pdop", "covariance"):
        P = np.eye(3) if kind == "covariance" else None
        v = make_objective(PlannerConfig(objective=kind), G, P).evaluate(UAV, UAV[None, :])
        assert np.isinf(v[0])
    with pytest.raises(ValueError, match="P_pos_enu_m2"):
        make_objective(PlannerConfig(objective="covariance"), G, np.eye(2))
    with pytest.raises(ValueError, match="G must be"):
        make_objective(PlannerConfig(), np.ones((5, 3)))
    with pytest.raises(ValueError, match="sigma_uwb_m"):
        make_objective(PlannerConfig(objective="weighted-pdop"), G, sigma_uwb_m=-1.0)
