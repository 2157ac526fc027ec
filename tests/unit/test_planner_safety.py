"""The keep-out zone's clearance and the companion's safety rule: a UGV inside the zone the
estimate's uncertainty inflates, with the range's evidence that the UAV is farther, steps
away from where the UAV may be (never toward it, and never holds when a step away exists);
the clearance is a lower bound of the true one whenever the truth lies where the discs and
the range allow (hypothesis), so an allowed step never takes the true distance below the
radius when the UGV's place was proved clear, and never lowers the proved figure."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from coopnav_mav.core.planner import PlannerConfig
from coopnav_mav.core.planner.keepout import Zone, range_floor_m
from coopnav_mav.core.planner.safety import safe_step
from coopnav_mav.core.planner.track import from_velocity

KEEP_M = 71.0  # the radius and its margin
CFG = PlannerConfig(strategy="feasible")


def _zone(centres_en_m, uav_radius_m: float, floor=None) -> Zone:
    """The keep-out round a UAV that stays put at each of ``centres`` (one hypothesis
    each), where the UAV may be anywhere within ``uav_radius_m`` of its centre."""
    tracks = [from_velocity(np.array([*c, 30.0]), np.zeros(3), np.array([0.0, 3.0]))
              for c in centres_en_m]  # fmt: skip
    return Zone.swept(tracks, KEEP_M, uav_radius_m, floor, KEEP_M)


def _closest(points_en_m, truth_en_m) -> np.ndarray:
    P = np.atleast_2d(points_en_m)
    return np.hypot(*(P[:, None, :] - np.atleast_2d(truth_en_m)[None]).transpose(2, 0, 1)).min(1)


def test_the_ranges_floor_is_the_horizontal_distance_less_the_reach():
    assert range_floor_m(100.0, 0.1, 30.0, 5.0, 3.0) == pytest.approx(
        np.sqrt(99.7**2 - 30.0**2) - 5.0, abs=1e-12, rel=0
    )
    assert range_floor_m(20.0, 0.1, 30.0, 5.0) is None  # no horizontal distance proved
    assert range_floor_m(float("nan"), 0.1, 30.0, 5.0) is None


def test_the_joint_bound_on_an_arc_matches_its_closed_form():
    """UAV within 60 m of (80, 0), at least 60 m from the UGV at the origin: where it may
    be nearest the UGV is the arc ``|y| = 60`` with ``cos(theta) >= 2/3``; from (-1, 0)
    its nearest point is the arc's end."""
    p = np.zeros(2)
    zone = _zone([(80.0, 0.0)], 60.0, (p, 60.0))
    half = np.arccos(2.0 / 3.0)
    end = 60.0 * np.array([np.cos(half), np.sin(half)])
    x = np.array([[-1.0, 0.0], [0.0, 0.0], [3.0, 0.0]])
    want = np.array([np.hypot(*(x[0] - end)), 60.0, 57.0]) - KEEP_M
    got = zone.clearance(x)
    # a lower bound, short of the truth by at most the samples' half spacing
    assert np.all(got <= want + 1e-9) and np.all(got >= want - 0.26), (got, want)
    # the discs alone prove nothing near (the UGV is 51 m inside them); by the range alone
    # the step away looks deeper (60 - 1 - 71 = -12 against -11): both together, shallower
    discs = Zone(zone.a_en_m, zone.b_en_m, zone.radius_m, None, KEEP_M).clearance(x)
    np.testing.assert_allclose(discs, [-50.0, -51.0, -54.0], rtol=0, atol=1e-9)
    assert got[0] > got[1] > 60.0 - 1.0 - KEEP_M


def test_a_ugv_inside_the_inflated_zone_steps_away_never_toward():
    """The UGV at the origin, inside the zone the estimate's 60 m inflates (it is 80 m
    from the estimate, the zone reaches 131 m), the range proving 60 m: the clearance is
    negative (not proved), the plan's step toward the UAV is refused, and the UGV backs
    away -- a full step, its clearance growing every epoch -- where on the range alone
    staying was the best it could prove and it was held."""
    p = np.zeros(2)
    c = np.array([80.0, 0.0])
    zone = _zone([c], 60.0, (p, 60.0))
    c_p = float(zone.clearance(p)[0])
    assert c_p < 0.0
    for toward in (c / 80.0, np.array([0.6, 0.8]), np.array([0.6, -0.8])):
        x, why = safe_step(CFG, p, p + toward * CFG.d_m, zone, zone)
        assert why == "keep-out: backing away", why
        assert np.hypot(*(x - p)) == pytest.approx(CFG.d_m, abs=1e-9, rel=0)
        assert np.dot(x - p, c - p) < 0.0  # away from the estimate, never toward it
        assert zone.clearance(x)[0] > c_p + 0.3
    # epoch after epoch (the range's floor moving with the UGV: the UAV stays put at the
    # estimate's far side) it leaves, and never turns back in
    truth = np.array([135.0, 0.0])
    q, last = p.copy(), -np.inf
    for _ in range(30):
        rho = float(np.hypot(*(truth - q))) - 5.0
        z = _zone([c], 60.0, (q.copy(), rho))
        now = float(z.clearance(q)[0])
        assert now >= last - 1e-9
        last = now
        q, why = safe_step(CFG, q, q + (c - q) / np.hypot(*(c - q)), z, z)
        if now >= 0.0:
            break
        assert why == "keep-out: backing away"
    assert last >= 0.0


def test_with_the_estimate_on_top_of_the_ugv_every_step_is_nearer_and_it_holds():
    """The discs round the UGV itself: where the UAV may be surrounds it, every step
    nears some of it, and the rule holds (it never trades a proved metre for a guess)."""
    p = np.array([10.0, -5.0])
    zone = _zone([p], 90.0, (p, 65.0))
    x, why = safe_step(CFG, p, p + np.array([1.0, 0.0]), zone, zone)
    assert why == "keep-out: holding" and np.array_equal(x, p)


def test_discs_and_range_that_disagree_leave_the_bounds_alone():
    """The discs all within the range's disc: no place is left for the UAV; the clearance
    is then what the discs or the range prove alone, never infinite."""
    p = np.zeros(2)
    zone = _zone([(20.0, 0.0)], 10.0, (p, 80.0))
    x = np.array([[0.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(zone.clearance(x), [80.0 - KEEP_M, 79.0 - KEEP_M], rtol=0, atol=1e-9)


xy = st.floats(-150.0, 150.0, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    legs=st.lists(st.tuples(xy, xy, xy, xy), min_size=1, max_size=3),
    uav_r=st.floats(0.0, 90.0),
    rho=st.floats(0.0, 160.0),
    px=xy,
    py=xy,
    pick=st.tuples(
        st.integers(0, 2), st.floats(0.0, 1.0), st.floats(0.0, 2 * np.pi), st.floats(0.0, 1.0)
    ),  # fmt: skip
    step_heading=st.floats(0.0, 2 * np.pi),
)
def test_an_allowed_step_never_takes_the_truth_closer_than_proved(
    legs, uav_r, rho, px, py, pick, step_heading
):
    """The truth anywhere the discs and the range allow: every point's clearance is at most
    its true distance less the radius, and the rule's step (whatever the plan asked) is
    clear of the truth when the UGV's place was proved clear, and never less clear than
    the UGV's place was proved otherwise."""
    p = np.array([px, py])
    a = np.array([[l[0], l[1]] for l in legs])
    b = np.array([[l[2], l[3]] for l in legs])
    zone = Zone(a, b, np.full(len(a), KEEP_M + uav_r), (p, rho), KEEP_M)
    i, f, ang, rad = pick
    i = i % len(a)
    truth = a[i] + f * (b[i] - a[i]) + np.sqrt(rad) * uav_r * np.array([np.cos(ang), np.sin(ang)])
    assume(np.hypot(*(truth - p)) >= rho)
    rng = np.random.default_rng(0)
    pts = np.vstack((p, p + rng.uniform(-80.0, 80.0, (200, 2))))
    got = zone.clearance(pts)
    assert np.all(got <= _closest(pts, truth) - KEEP_M + 1e-7)
    plan = p + CFG.d_m * np.array([np.cos(step_heading), np.sin(step_heading)])
    x, _ = safe_step(CFG, p, plan, zone, zone)
    proved = float(zone.clearance(p)[0])
    true_after = float(_closest(x, truth)[0]) - KEEP_M
    assert true_after >= min(proved, 0.0) - 1e-7
    assert float(zone.clearance(x)[0]) >= min(proved, 0.0) - 1e-7
