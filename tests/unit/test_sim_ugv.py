"""UGV motion limits and geofences (property tests) and UWB LOS geometry."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.types import UgvGoto
from sitl_sim.scenario import Building, ScenarioError, UgvSpec, load_scenario
from sitl_sim.ugv import Ugv, first_crossing, point_in_polygons
from sitl_sim.uwb import segment_blocked

FRAME = LocalFrame(0.7, -1.2, 100.0)
FENCES = (
    ((10.0, -5.0), (20.0, -5.0), (20.0, 5.0), (10.0, 5.0)),
    (
        (-30.0, -30.0),
        (-5.0, -30.0),
        (-5.0, -20.0),
        (-20.0, -20.0),
        (-20.0, 10.0),
        (-30.0, 10.0),
    ),  # L
)
coord = st.floats(-60.0, 60.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    targets=st.lists(st.tuples(coord, coord), min_size=1, max_size=6),
    step=st.floats(0.1, 3.0),
    every=st.integers(1, 40),
)
def test_never_exceeds_its_step_and_never_enters_the_fence(targets, step, every):
    ugv = Ugv(
        UgvSpec(start_enu_m=(0.0, 0.0), max_step_m=step, failsafe_timeout_s=1e9), FRAME, FENCES
    )
    t = 0.0
    pos = [ugv.pos_enu_m[:2].copy()]
    for i in range(120):
        if i % every == 0:
            e, n = targets[(i // every) % len(targets)]
            ugv.apply(UgvGoto(t, FRAME.enu2ecef(np.array([e, n, 0.0]))), t)
        t += 1.0
        ugv.step(t, 1.0)
        pos.append(ugv.pos_enu_m[:2].copy())
    p = np.array(pos)
    assert np.all(np.linalg.norm(np.diff(p, axis=0), axis=1) <= step + 1e-9)
    assert not np.any(point_in_polygons(p, [np.array(f) for f in FENCES]))
    for a, b in zip(p[:-1], p[1:], strict=True):
        if np.any(a != b):
            assert not np.isfinite(first_crossing(a, b, [np.array(f) for f in FENCES]))


def test_stops_at_the_fence_and_start_inside_is_refused():
    ugv = Ugv(UgvSpec(start_enu_m=(0.0, 0.0), max_step_m=1.0), FRAME, FENCES)
    for k in range(30):
        ugv.apply(UgvGoto(float(k), FRAME.enu2ecef(np.array([15.0, 0.0, 0.0]))), float(k))
        ugv.step(float(k + 1), 1.0)
    assert 9.99 - 1e-9 <= ugv.pos_enu_m[0] < 10.0
    try:
        Ugv(UgvSpec(start_enu_m=(15.0, 0.0)), FRAME, FENCES)
    except ScenarioError:
        pass
    else:
        raise AssertionError("start inside a fence accepted")


def test_segment_blocked_by_a_box():
    b = Building(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)), 20.0)
    a = np.array(
        [[-5.0, 5.0, 1.0], [-5.0, 5.0, 1.0], [-5.0, 5.0, 25.0], [-5.0, -5.0, 1.0], [5.0, 5.0, 30.0]]
    )
    c = np.array(
        [
            [15.0, 5.0, 1.0],
            [15.0, 5.0, 50.0],
            [15.0, 5.0, 25.0],
            [15.0, -5.0, 1.0],
            [5.0, 5.0, 25.0],
        ]
    )
    # through the wall; over it only once above the roof at the entry; above; beside; vertical above
    np.testing.assert_array_equal(segment_blocked(a, c, [b]), [True, True, False, False, False])
    a2 = np.array([[-5.0, 5.0, 1.0]])
    assert segment_blocked(a2, np.array([[-3.0, 5.0, 60.0]]), [b])[0] == np.False_


def test_site_buildings_match_the_masks():
    sc = load_scenario("building", seed=3)
    (bld,) = sc.buildings
    az = np.radians(sc.site.wall_az_deg)
    toward = np.array([np.sin(az), np.cos(az)])
    # the wall face is wall_dist_m away toward the wall azimuth; the UAV is outside
    assert not point_in_polygons(np.zeros(2), [np.array(bld.footprint_en_m)])[0]
    assert point_in_polygons((sc.site.wall_dist_m + 1.0) * toward, [np.array(bld.footprint_en_m)])[
        0
    ]
    el_top = np.arctan2(bld.height_m - sc.uav.height_agl_m, sc.site.wall_dist_m)
    assert np.degrees(el_top) == pytest.approx(sc.site.block_el_deg)
    canyon = load_scenario("urban-canyon", seed=3)
    assert len(canyon.buildings) == 2 and load_scenario("open-sky").buildings == ()
