"""Trajectories: analytic derivatives against finite differences, flyable envelopes."""

import numpy as np
import pytest

from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.ins import body_rate_from_euler
from sitl_sim.scenario import load_scenario
from sitl_sim.trajectory import (
    Hover,
    Loiter,
    Racetrack,
    dcm_b2ned,
    euler_from_kinematics,
    truth_ecef,
)

TRAJS = [Hover(), Loiter(), Racetrack(), Racetrack(heading_rad=1.1, sharpness=5.0)]


def _fd(f, t, h):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("traj", TRAJS, ids=lambda t: type(t).__name__)
def test_derivatives_match_finite_differences(traj):
    t = np.linspace(0.0, 300.0, 157)
    h = 1e-4
    k = traj.kinematics(t)
    np.testing.assert_allclose(
        _fd(lambda s: traj.kinematics(s).pos_enu_m, t, h), k.vel_enu_mps, rtol=0, atol=1e-6
    )
    np.testing.assert_allclose(
        _fd(lambda s: traj.kinematics(s).vel_enu_mps, t, h), k.acc_enu_mps2, atol=1e-6
    )
    np.testing.assert_allclose(
        _fd(lambda s: traj.kinematics(s).acc_enu_mps2, t, h), k.jerk_enu_mps3, atol=1e-6
    )
    dyaw = _fd(lambda s: np.unwrap(traj.kinematics(s).yaw_rad), t, h)
    np.testing.assert_allclose(np.mod(dyaw + np.pi, 2 * np.pi) - np.pi, k.yaw_rate_rps, atol=1e-6)


@pytest.mark.parametrize("traj", TRAJS, ids=lambda t: type(t).__name__)
def test_body_rate_is_the_attitude_derivative(traj):
    t = np.linspace(1.0, 200.0, 61)
    h = 1e-5
    e, de = euler_from_kinematics(traj.kinematics(t))
    w = body_rate_from_euler(e, de)
    C = dcm_b2ned(e)
    Cd = (dcm_b2ned(euler_from_kinematics(traj.kinematics(t + h))[0]) - dcm_b2ned(
        euler_from_kinematics(traj.kinematics(t - h))[0])) / (2 * h)  # fmt: skip
    Wx = np.einsum("nji,njk->nik", C, Cd)  # C^T dC/dt = [w x]
    np.testing.assert_allclose(
        np.column_stack((Wx[:, 2, 1], Wx[:, 0, 2], Wx[:, 1, 0])), w, atol=1e-7
    )
    np.testing.assert_allclose(
        np.einsum("nji,njk->nik", C, C), np.broadcast_to(np.eye(3), C.shape), atol=1e-12
    )


@pytest.mark.parametrize("name", ["urban-canyon", "building", "open-sky"])
def test_presets_fly_20_to_60_m_above_ground_smoothly(name):
    sc = load_scenario(name, seed=1)
    k = sc.trajectory().kinematics(np.arange(0.0, 600.0, 0.5))
    h = k.pos_enu_m[:, 2]
    assert h.min() >= 20.0 and h.max() <= 60.0
    assert np.max(np.linalg.norm(k.acc_enu_mps2, axis=1)) < 5.0  # well under 0.5 g
    e, _ = euler_from_kinematics(k)
    assert np.max(np.abs(e[:, :2])) < np.radians(30.0)


def test_racetrack_runs_along_the_street_inside_the_canyon():
    sc = load_scenario("urban-canyon", seed=2)
    tr = sc.trajectory()
    k = tr.kinematics(np.arange(0.0, tr.lap_period_s, 0.1))
    hd = np.radians(sc.site.street_heading_deg)
    cross = k.pos_enu_m[:, 0] * np.cos(hd) - k.pos_enu_m[:, 1] * np.sin(hd)
    along = k.pos_enu_m[:, 0] * np.sin(hd) + k.pos_enu_m[:, 1] * np.cos(hd)
    assert np.max(np.abs(cross)) <= sc.uav.racetrack_width_m / 2 + 1e-9 < sc.site.dist_right_m
    assert np.ptp(along) == pytest.approx(sc.uav.racetrack_length_m, abs=0.1)
    speed = np.linalg.norm(k.vel_enu_mps[:, :2], axis=1)
    assert speed.min() > 1.0  # never hovers, so yaw along the velocity is defined


def test_truth_ecef_is_consistent():
    fr = LocalFrame(0.6, -1.3, 200.0)
    tr = Racetrack()
    t = np.linspace(0, 50, 11)
    te = truth_ecef(tr, fr, t)
    np.testing.assert_allclose(
        fr.ecef2enu(te.pos_ecef_m), tr.kinematics(t).pos_enu_m, rtol=0, atol=1e-6
    )
    q = te.q_b2e_wxyz()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(q[:, 0] >= 0)
