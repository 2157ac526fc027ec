"""The UGV: motion limits and geofences (property tests), its navigation solution, steering
on it, the GCS failsafe's timing, and UWB LOS geometry."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.types import UgvGoto, UgvHold
from sitl_sim.endpoints.ugv import GcsFailsafe
from sitl_sim.scenario import Building, ScenarioError, UgvSpec, load_scenario
from sitl_sim.ugv import Ugv, UgvNav, first_crossing, point_in_polygons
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


def _fix(pos_ecef, err_enu, ok=True) -> dict:
    """A one-epoch standalone-fix table: the truth plus ``err_enu`` (ENU metres)."""
    return {
        "fix_type": np.array([3 if ok else 0]),
        "pos_ecef_m": (pos_ecef + FRAME.vec_enu2ecef(np.asarray(err_enu, float)))[None, :],
        "vel_ecef_mps": np.zeros((1, 3)),
        "hacc_m": np.array([1.5]),
        "vacc_m": np.array([2.5]),
    }


def _epoch(ugv: Ugv, err_enu=(0.0, 0.0, 0.0), ok=True, dt=1.0):
    """One GNSS epoch as the world runs it: move on the last estimate, then the new fix
    updates the estimate.  Returns the estimate (ENU) and the truth (ENU)."""
    ugv.step(dt)
    pos = FRAME.enu2ecef(ugv.pos_enu_m)
    ugv.nav.update(dt, pos[None], FRAME.vec_enu2ecef(ugv.vel_enu_mps)[None], _fix(pos, err_enu, ok))
    return ugv.nav_pos_enu_m, ugv.pos_enu_m.copy()


def _goto(ugv: Ugv, e: float, n: float) -> bool:
    return ugv.apply(UgvGoto(0.0, FRAME.enu2ecef(np.array([e, n, 0.0]))))


@settings(max_examples=60, deadline=None)
@given(
    targets=st.lists(st.tuples(coord, coord), min_size=1, max_size=6),
    step=st.floats(0.1, 3.0),
    every=st.integers(1, 40),
    seed=st.integers(0, 2**16),
)
def test_never_exceeds_its_step_and_never_enters_the_fence(targets, step, every, seed):
    rng = np.random.default_rng(seed)
    ugv = Ugv(UgvSpec(start_enu_m=(0.0, 0.0), max_step_m=step), FRAME, FENCES)
    pos = [ugv.pos_enu_m[:2].copy()]
    for i in range(120):
        if i % every == 0:
            _goto(ugv, *targets[(i // every) % len(targets)])
        pos.append(_epoch(ugv, rng.normal(0.0, 2.0, 3))[1][:2])
    p = np.array(pos)
    assert np.all(np.linalg.norm(np.diff(p, axis=0), axis=1) <= step + 1e-9)
    assert not np.any(point_in_polygons(p, [np.array(f) for f in FENCES]))
    for a, b in zip(p[:-1], p[1:], strict=True):
        if np.any(a != b):
            assert not np.isfinite(first_crossing(a, b, [np.array(f) for f in FENCES]))


def test_stops_at_the_fence_and_start_inside_is_refused():
    ugv = Ugv(UgvSpec(start_enu_m=(0.0, 0.0), max_step_m=1.0), FRAME, FENCES)
    _epoch(ugv)
    _goto(ugv, 15.0, 0.0)
    for _ in range(30):
        _epoch(ugv)
    assert 9.99 - 1e-9 <= ugv.pos_enu_m[0] < 10.0
    with pytest.raises(ScenarioError):
        Ugv(UgvSpec(start_enu_m=(15.0, 0.0)), FRAME, FENCES)


# ------------------------------------------------------------------ steering on the estimate
@pytest.mark.parametrize("tau_s", [0.0, 5.0])
def test_reaches_the_target_in_its_own_frame(tau_s):
    """A fix biased by b: after one command the UGV ends within the tolerance of the target
    in its own frame, its truth b from its estimate (a Rover reaches its waypoint in its
    EKF's frame), and holds."""
    spec = UgvSpec(start_enu_m=(0.0, 0.0), nav_tau_s=tau_s)
    ugv = Ugv(spec, FRAME)
    b = np.array([1.7, -2.4, 4.0])
    _epoch(ugv, b)
    target = np.array([3.0, 20.0])
    assert _goto(ugv, *target)
    track = [_epoch(ugv, b) for _ in range(30)]
    est, true = track[-1]
    steps = np.linalg.norm(np.diff([t[:2] for _, t in track], axis=0), axis=1)
    assert np.all(steps <= spec.max_step_m + 1e-9)
    assert np.linalg.norm(target - est[:2]) <= spec.arrive_tol_m
    np.testing.assert_allclose(est - true, b, rtol=0, atol=1e-6)
    miss = np.linalg.norm(target - true[:2]) - np.linalg.norm(b[:2])
    assert abs(miss) <= spec.arrive_tol_m
    assert ugv.arrived and np.all(steps[-5:] == 0.0)  # arrived and holding
    assert ugv.target_enu_m is not None  # the target stays (reported, as Rover does)


def test_reaches_the_target_with_a_jittering_fix_and_stops_chasing():
    """White 1 m fix noise: final |target - est| <= tol, |target - true| = |est - true|
    within the tolerance, and once arrived the UGV no longer moves whatever the noise."""
    rng = np.random.default_rng(4)
    spec = UgvSpec(start_enu_m=(0.0, 0.0))
    ugv = Ugv(spec, FRAME)
    _epoch(ugv, rng.normal(0, 1.0, 3))
    target = np.array([-12.0, 15.0])
    _goto(ugv, *target)
    for _ in range(40):
        _epoch(ugv, rng.normal(0, 1.0, 3))
    assert ugv.arrived
    parked = ugv.pos_enu_m.copy()
    est, true = _epoch(ugv, rng.normal(0, 1.0, 3))
    err_h = np.linalg.norm(est[:2] - true[:2])
    assert abs(np.linalg.norm(target - true[:2]) - err_h) <= spec.arrive_tol_m
    for _ in range(100):
        _epoch(ugv, rng.normal(0, 3.0, 3))
    np.testing.assert_array_equal(ugv.pos_enu_m, parked)


@pytest.mark.parametrize("tau_s", [0.0, 5.0])
def test_a_parked_ugv_never_moves_whatever_the_fix_jitter(tau_s):
    """No target, or a companion sending the position the UGV reported as its target
    every epoch (the old simulator crept by its fix error that way, up to 1 m an epoch)."""
    rng = np.random.default_rng(8)
    for resend in (False, True):
        ugv = Ugv(UgvSpec(start_enu_m=(5.0, -3.0), nav_tau_s=tau_s), FRAME)
        start = ugv.pos_enu_m.copy()
        for _ in range(200):
            if resend and ugv.nav_pos_ecef_m is not None:
                ugv.apply(UgvGoto(0.0, ugv.nav_pos_ecef_m))
            _epoch(ugv, rng.normal(0, 3.0, 3) + [4.0, 0.0, 0.0])
        np.testing.assert_array_equal(ugv.pos_enu_m, start)


def test_hold_mode_change_and_disarm_clear_the_target():
    ugv = Ugv(UgvSpec(start_enu_m=(0.0, 0.0)), FRAME)
    _epoch(ugv)
    for clear in (
        lambda: ugv.apply(UgvHold(0.0)),
        lambda: ugv.set_mode("HOLD", True),
        lambda: ugv.set_mode("GUIDED", False),
    ):
        ugv.set_mode("GUIDED", True)
        assert _goto(ugv, 0.0, 30.0) and ugv.target_enu_m is not None
        _epoch(ugv)
        clear()
        assert ugv.target_enu_m is None
        ugv.set_mode("GUIDED", True)  # re-entering GUIDED does not bring it back
        before = ugv.pos_enu_m.copy()
        _epoch(ugv)
        np.testing.assert_array_equal(ugv.pos_enu_m, before)
    ugv.set_mode("HOLD", True)
    assert not _goto(ugv, 0.0, 30.0) and ugv.rejected == 1


def test_no_motion_before_the_first_fix():
    ugv = Ugv(UgvSpec(start_enu_m=(0.0, 0.0)), FRAME)
    _goto(ugv, 10.0, 0.0)
    for _ in range(3):
        est, true = _epoch(ugv, ok=False)
        assert est is None and true[0] == 0.0
    _epoch(ugv)  # first fix: the estimate exists from now on
    assert _epoch(ugv)[1][0] == pytest.approx(1.0)


# ------------------------------------------------------------------ the navigation solution
def test_nav_error_is_the_low_pass_of_the_fix_error_with_perfect_odometry():
    """err_k = (1 - a) err_{k-1} + a fix_err_k, err_0 = fix_err_0 (scipy's lfilter as the
    reference) while the UGV drives; without a fix the error is carried by odometry."""
    rng = np.random.default_rng(11)
    spec = UgvSpec(start_enu_m=(0.0, 0.0), nav_tau_s=4.0)
    ugv = Ugv(spec, FRAME)
    n = 60
    walk = np.cumsum(rng.normal(0, 0.3, (n, 3)), axis=0) + rng.normal(0, 1.0, (n, 3))
    est, true = zip(*[_epoch(ugv, walk[0])], strict=True)
    est, true = list(est), list(true)
    _goto(ugv, 40.0, 25.0)
    for k in range(1, n):
        e, t = _epoch(ugv, walk[k])
        est.append(e)
        true.append(t)
    err = np.array(est) - np.array(true)
    a = 1.0 - np.exp(-1.0 / spec.nav_tau_s)
    ref = lfilter([a], [1.0, -(1.0 - a)], walk, axis=0, zi=((1.0 - a) * walk[:1]))[0]
    np.testing.assert_allclose(err, ref, rtol=0, atol=1e-6)
    assert np.linalg.norm(np.array(true[-1]) - true[0]) > 20.0  # it did drive
    # no fix for 5 epochs while driving: the error stays what it was
    for _ in range(5):
        e, t = _epoch(ugv, rng.normal(0, 5.0, 3), ok=False)
        np.testing.assert_allclose(e - t, err[-1], rtol=0, atol=1e-6)


def test_nav_velocity_accuracy_and_the_raw_fix_for_tau_zero():
    pos = FRAME.enu2ecef(np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.5], [2.0, 0.0, 0.5]]))
    vel = np.tile(FRAME.vec_enu2ecef(np.array([1.0, 0.0, 0.0])), (3, 1))
    errs = np.array([[1.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    fix = {
        "fix_type": np.array([3, 3, 0]),
        "pos_ecef_m": pos + np.array([FRAME.vec_enu2ecef(e) for e in errs]),
        "vel_ecef_mps": vel + 0.25,
        "hacc_m": np.array([1.0, 2.0, 9.0]),
        "vacc_m": np.array([3.0, 4.0, 9.0]),
    }
    nav = UgvNav(2.0)
    est, vest, hacc, vacc = nav.update(1.0, pos, vel, fix)
    a = 1.0 - np.exp(-0.5)
    de = FRAME.vec_enu2ecef(np.array([2.0 * a, 0.0, 0.0]))  # err_1 - err_0
    np.testing.assert_allclose(vest[0], vel[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(vest[1], vel[1] + de, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vest[2], vel[2], rtol=0, atol=1e-9)  # odometry only
    np.testing.assert_array_equal(hacc, [1.0, 2.0, 2.0])  # the fix's, held without one
    np.testing.assert_array_equal(vacc, [3.0, 4.0, 4.0])
    raw = UgvNav(0.0)
    est0, vest0, hacc0, _ = raw.update(1.0, pos, vel, fix)
    np.testing.assert_array_equal(est0[:2], fix["pos_ecef_m"][:2])
    np.testing.assert_array_equal(est0[2], fix["pos_ecef_m"][1])  # the last good fix held
    np.testing.assert_array_equal(vest0[2], fix["vel_ecef_mps"][1])
    none = UgvNav(5.0).update(1.0, pos, vel, {**fix, "fix_type": np.zeros(3, int)})
    assert np.all(np.isnan(none[0])) and np.all(np.isinf(none[2]))


# ------------------------------------------------------------------ the GCS failsafe
def test_gcs_failsafe_timing_like_rover():
    """FS_GCS_TIMEOUT without a heartbeat raises the condition; FS_TIMEOUT later the
    action fires (not in HOLD); heartbeats back clear it; never before a first one."""
    params = {"FS_GCS_ENABLE": 1.0, "FS_GCS_TIMEOUT": 5.0, "FS_TIMEOUT": 1.5}
    fs = GcsFailsafe(params)
    assert fs.check(100.0, "GUIDED") is None  # no GCS ever seen
    fs.heartbeat(0.0)
    assert [fs.check(t, "GUIDED") for t in (4.9, 5.0, 6.5)] == [None, None, None]
    assert fs.check(6.51, "GUIDED") == "failsafe" and fs.check(7.0, "HOLD") is None
    fs.heartbeat(8.0)
    assert fs.check(8.1, "HOLD") == "cleared" and fs.check(8.2, "HOLD") is None
    assert fs.count == 1
    # lost while in HOLD: nothing; switching to GUIDED while still lost: at once
    assert fs.check(20.0, "HOLD") is None and fs.check(30.0, "HOLD") is None
    assert fs.check(30.1, "GUIDED") == "failsafe"
    params["FS_GCS_ENABLE"] = 0.0
    off = GcsFailsafe(params)
    off.heartbeat(0.0)
    assert off.check(60.0, "GUIDED") is None


def test_scenario_ugv_fields_and_the_removed_timeout():
    u = load_scenario("urban-canyon").ugv
    assert (u.arrive_tol_m, u.nav_tau_s, u.fs_gcs_enable) == (0.5, 5.0, True)
    assert (u.fs_gcs_timeout_s, u.fs_timeout_s) == (5.0, 1.5)
    with pytest.raises(ScenarioError, match="failsafe_timeout_s was removed"):
        load_scenario("open-sky", ugv__failsafe_timeout_s=3.0)
    for bad in ({"ugv__nav_tau_s": -1.0}, {"ugv__arrive_tol_m": 0.0},
                {"ugv__fs_gcs_timeout_s": 0.0}, {"ugv__fs_gcs_enable": 1}):  # fmt: skip
        with pytest.raises(ScenarioError):
            load_scenario("open-sky", **bad)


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
