"""The keep-out zone and the geofence: the printed rule's intent in every quadrant, starts
inside the circle, and 10,000 random planner steps that never break the rules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from coopnav_mav.core import dop, frames
from coopnav_mav.core.planner import PlannerConfig, plan_step, resolve_keepout
from coopnav_mav.core.planner.geofence import (
    distance_to_boundary,
    inside_polygon,
    segments_cross_boundary,
)

TOL_M = 1e-7  # float round-off of points placed on the circle

finite = st.floats(-300.0, 300.0, allow_nan=False)


def test_on_the_axis_the_printed_formula_and_ours_agree():
    """Where Eq. 16-17 are well posed (UAV at the origin, UGV on the east axis, m = 0) they
    put the UGV at (R, 0); so do we."""
    x, why = resolve_keepout(np.array([70.5, 0.0]), np.array([69.5, 0.0]), np.zeros(2), 70, 1)
    np.testing.assert_allclose(x, [70.0, 0.0], rtol=0, atol=1e-12)
    assert "keep-out" in why


@pytest.mark.parametrize("quadrant", [(1, 1), (-1, 1), (-1, -1), (1, -1)])
def test_radial_projection_in_every_quadrant(quadrant):
    """A step straight at the UAV ends on the circle on the UGV's own side."""
    c = np.array([-40.0, 25.0])
    sx, sy = quadrant
    p = c + 70.4 * np.array([sx * 0.6, sy * 0.8])
    g = p + 1.0 * (c - p) / np.linalg.norm(c - p)
    x, _ = resolve_keepout(p, g, c, 70.0, 1.0)
    np.testing.assert_allclose(x, c + 70.0 * np.array([sx * 0.6, sy * 0.8]), rtol=0, atol=1e-9)


def test_far_goal_inside_slides_a_full_step_along_the_circle():
    c, R = np.zeros(2), 70.0
    p = np.array([70.0, 0.0])
    goal = np.array([0.0, 30.0])  # inside the zone, north-west of the UGV
    x, _ = resolve_keepout(p, goal, c, R, 1.0)
    assert np.hypot(*x) == pytest.approx(R, abs=1e-9)
    assert np.linalg.norm(x - p) == pytest.approx(1.0, abs=1e-9)
    assert x[1] > 0  # toward the goal's side
    # ... and stops at the boundary point nearest the goal.
    y, _ = resolve_keepout(np.array([0.3, 70.0 - 1e-4]) * [1, 1], goal, c, R, 1.0)
    np.testing.assert_allclose(y, [0.0, 70.0], rtol=0, atol=1e-6)


def test_start_deep_inside_backs_straight_out():
    c = np.array([5.0, 5.0])
    p = np.array([-10.0, 25.0])
    x, why = resolve_keepout(p, p + [0.5, -0.5], c, 70.0, 2.0)
    out = (p - c) / np.linalg.norm(p - c)
    np.testing.assert_allclose(x, p + 2.0 * out, rtol=0, atol=1e-12)
    assert "inside" in why
    x0, _ = resolve_keepout(c, c + [0.0, -0.5], c, 70.0, 2.0)  # on top of the UAV
    np.testing.assert_allclose(x0, c + [0.0, -2.0], rtol=0, atol=1e-12)


@settings(max_examples=2000, deadline=None, derandomize=True)
@given(
    cx=finite,
    cy=finite,
    r=st.floats(0.0, 200.0),
    ang=st.floats(0.0, 2 * np.pi),
    gang=st.floats(0.0, 2 * np.pi),
    R=st.floats(1.0, 100.0),
    d=st.floats(0.05, 5.0),
    gdist=st.floats(0.0, 150.0),
)
def test_keepout_rule_properties(cx, cy, r, ang, gang, R, d, gdist):
    c = np.array([cx, cy])
    p = c + r * np.array([np.cos(ang), np.sin(ang)])
    g = p + gdist * np.array([np.cos(gang), np.sin(gang)])
    x, _ = resolve_keepout(p, g, c, R, d)
    rp, rx = np.linalg.norm(p - c), np.linalg.norm(x - c)
    assert np.linalg.norm(x - p) <= d * (1 + 1e-9) + 1e-12
    if rp >= R:
        assert rx >= R - TOL_M
        assert np.linalg.norm(x - g) <= np.linalg.norm(p - g) + 1e-9
    else:  # starts inside: leaves as fast as a step allows
        assert rx >= min(rp + d, R) - TOL_M


def test_polygon_helpers_agree_with_matplotlib():
    rng = np.random.default_rng(0)
    poly = np.array([[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10.0]])
    pts = rng.uniform(-2, 12, (400, 2))
    ref = MplPath(poly).contains_points(pts)
    np.testing.assert_array_equal(inside_polygon(pts, poly), ref)
    np.testing.assert_allclose(
        distance_to_boundary(np.array([[7.0, 7.0], [2.0, 11.0], [5.0, 11.0]]), poly),
        [3.0, 1.0, 2**0.5],
        rtol=0,
        atol=1e-12,
    )
    # Both ends inside the L but the segment cuts the notch.
    assert segments_cross_boundary(np.array([8.0, 2.0]), np.array([[2.0, 8.0]]), poly)[0]
    assert not segments_cross_boundary(np.array([1.0, 1.0]), np.array([[2.0, 8.0]]), poly)[0]


# ----------------------------------------------------------------------------------------
# random walks of the whole planner: 100 examples x 100 steps = 10,000 steps

FENCE = np.array(
    [[-160.0, -160.0], [160.0, -160.0], [160.0, 30.0], [40.0, 30.0], [40.0, 160.0], [-160, 160]]
)
FENCE_PATH = MplPath(FENCE)
STEPS = 100


def _random_G(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(3, 9))  # 3 satellites: singular until the range is added
    az = rng.uniform(0, 2 * np.pi, n)
    el = rng.uniform(np.radians(10), np.radians(85), n)
    return dop.geometry_matrix(frames.enu_from_azel(az, el))


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    strategy=st.sampled_from(["greedy", "regional", "feasible"]),
    objective=st.sampled_from(["pdop", "weighted-pdop", "covariance"]),
    fenced=st.booleans(),
)
def test_random_walks_never_break_the_rules(seed, strategy, objective, fenced):
    rng = np.random.default_rng(seed)
    d = float(rng.choice([0.5, 1.0, 2.0]))
    R = float(rng.choice([20.0, 70.0]))
    cfg = PlannerConfig(
        strategy=strategy,
        objective=objective,
        d_m=d,
        keepout_radius_m=R,
        geofence_enu_m=FENCE if fenced else None,
        grid_size_m=float(rng.choice([20.0, 50.0])),
        grid_step_m=2.0,
        horizon_s=10.0,
        feasible_step_m=2.0,
    )
    uav = np.array([*rng.uniform(-30, 30, 2), 30.0])
    while True:  # start anywhere in the fence, inside the zone or not
        ugv = np.array([*rng.uniform(-150, 150, 2), 0.0])
        if not fenced or FENCE_PATH.contains_point(ugv[:2]):
            break
    G = _random_G(rng)
    P = np.diag(rng.uniform(0.5, 20.0, 3)) if objective == "covariance" else None
    for k in range(STEPS):
        if k % 25 == 0:
            G = _random_G(rng)
        uav = uav + np.r_[rng.normal(0, 1.5, 2), 0.0]  # the zone moves onto the UGV at times
        r = plan_step(cfg, G, uav, ugv, P_pos_enu_m2=P)
        nxt = r.next_pos_ugv_enu_m
        assert nxt.shape == (3,) and nxt[2] == ugv[2]
        assert np.linalg.norm(nxt - ugv) <= d * (1 + 1e-9)
        rp = np.hypot(*(ugv[:2] - uav[:2]))
        rn = np.hypot(*(nxt[:2] - uav[:2]))
        if fenced:
            assert FENCE_PATH.contains_point(nxt[:2])
            assert not segments_cross_boundary(ugv[:2], nxt[None, :2], FENCE)[0]
        if rp >= R:
            assert rn >= R - TOL_M, (k, r.reason)
        elif not fenced:
            assert rn >= min(rp + d, R) - TOL_M, (k, r.reason)
        else:
            assert rn > rp or "geofence" in r.reason
        ugv = nxt
