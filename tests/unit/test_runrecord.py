"""The run record: joins by epoch and by time, closed-form errors and summary, the
summary's keys, and an empty run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from coopnav_mav.core import frames
from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.runrecord import (
    PATH_DEADBAND_M,
    SUMMARY_KEYS,
    RecordBuilder,
    RunCounters,
    path_length_m,
    run_summary,
)
from coopnav_mav.core.types import (
    GnssEpoch,
    NavSolution,
    PlannerStatus,
    Truth,
    UgvGoto,
    UgvHold,
    UwbRange,
    VehicleState,
)

FRAME = LocalFrame(np.radians(47.0), np.radians(8.0), 400.0)
T0 = 2200 * 604800.0
OFFSET = np.array([0.3, -0.4, 1.2])


def _truth(t: float, enu) -> Truth:
    return Truth(t, "uav", FRAME.enu2ecef(enu), np.zeros(3), np.array([1.0, 0, 0, 0]))


def _sol(t: float, seq: int, enu, health=NavHealth.INITIALISED, **kw) -> NavSolution:
    cov = np.diag([0.04, 0.09, 0.25])
    return NavSolution(t, seq, FRAME.enu2ecef(enu), np.zeros(3), cov, health=health, **kw)


def _ugv(t: float, enu) -> VehicleState:
    return VehicleState(t, "ugv", FRAME.enu2ecef(enu), np.zeros(3), "GUIDED", True)


def _epoch(t: float, seq: int, rx_enu) -> GnssEpoch:
    n = 4
    az = np.radians([10.0, 100.0, 200.0, 300.0])
    el = np.radians([20.0, 45.0, 60.0, 75.0])
    sat = FRAME.enu2ecef(rx_enu) + 2.2e7 * frames.enu_from_azel(az, el) @ FRAME.R_enu2ecef.T
    z = np.zeros(n)
    return GnssEpoch(t, "uav", seq, ("G01", "G07", "G12", "G30"), z + 2e7, z, z,
                     np.array([35.0, 40.0, 45.0, 50.0]), z + 0.19, np.ones(n, bool),
                     np.zeros(n, bool), sat, np.zeros((n, 3)), z)  # fmt: skip


def _run(n: int = 10, *, truth: bool = True, ugv_truth: bool = False) -> RecordBuilder:
    """The UAV hovers at (0, 0, 30); the UGV drives 1 m east per epoch from (-50, 20, 0);
    the solution is truth + OFFSET; every second epoch a range; the planner status comes
    *before* its solution at odd epochs."""
    b = RecordBuilder(FRAME)
    uav = np.array([0.0, 0.0, 30.0])
    for k in range(n):
        t = T0 + k
        if truth:
            b.add(_truth(t, uav))
        b.add(_epoch(t, k, uav))
        b.add(_ugv(t, [-50.0 + k, 20.0, 0.0]))
        if ugv_truth:
            b.add(Truth(t, "ugv", FRAME.enu2ecef([-50.0 + k, 20.0, 0.0]), np.zeros(3),
                        np.array([1.0, 0, 0, 0])))  # fmt: skip
        if k % 2 == 0:
            b.add(UwbRange(t, 60.0 + k, 0.05, FRAME.enu2ecef([-50.0 + k, 20.0, 0.0]), 1.0, 2.0))
        target = FRAME.enu2ecef([-49.0 + k, 20.0, 0.0])
        status = PlannerStatus(t, k, "regional", target, 70.0, predicted_pdop=2.0)
        if k % 2:
            b.add(status)
        health = NavHealth.INITIALISED | (NavHealth.UWB_USED if k % 2 == 0 else 0)
        b.add(_sol(t, k, uav + OFFSET, health, pdop_gnss=8.0 + k, pdop_aug=3.0,
                   uwb_residual_m=0.01 * k, uwb_test_ratio=0.1))  # fmt: skip
        if k % 2 == 0:
            b.add(status)
        b.add(UgvGoto(t, target, k) if k < n - 1 else UgvHold(t, k))
    return b


def test_record_joins_and_closed_form_numbers():
    r = _run().build()
    assert r.n_epochs == 10 and r.has_truth
    np.testing.assert_allclose(r.error_enu_m, np.tile(OFFSET, (10, 1)), rtol=0, atol=1e-6)
    np.testing.assert_allclose(r.sigma_enu_m[0], [0.2, 0.3, 0.5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.ugv_pos_enu_m[:, 0], -50.0 + np.arange(10), rtol=0, atol=1e-6)
    # the planner status joins its epoch whether it came before or after the solution
    np.testing.assert_allclose(r.planner_target_enu_m[:, 0], -49.0 + np.arange(10), rtol=0,
                               atol=1e-6)  # fmt: skip
    assert np.all(r.keepout_radius_m == 70.0) and r.strategy == "regional"
    assert np.isnan(r.ugv_goto_enu_m[-1]).all() and r.ugv_hold.tolist() == [False] * 9 + [True]
    assert (r.gotos, r.holds, r.uwb_ranges) == (9, 1, 5)
    np.testing.assert_array_equal(
        r.uwb_range_m, [60.0 + k if k % 2 == 0 else np.nan for k in range(10)]
    )
    # satellites seen from the solution: the az/el they were placed at, from 30 m + OFFSET
    assert r.sat_ids == ("G01", "G07", "G12", "G30")
    np.testing.assert_allclose(np.degrees(r.sat_az_rad[0]), [10, 100, 200, 300], atol=1e-4)
    np.testing.assert_allclose(np.degrees(r.sat_el_rad[0]), [20, 45, 60, 75], atol=1e-4)
    np.testing.assert_array_equal(r.sat_cn0_dbhz[3], [35, 40, 45, 50])
    with pytest.raises(ValueError):
        r.pos_enu_m[0, 0] = 1.0  # read-only


def test_summary_has_exactly_the_live_apps_keys_and_closed_form_values():
    r = _run().build()
    counters = RunCounters(messages_in=123, messages_out=45, acks=9, rejected={"bad_crc": 2})
    s = run_summary(r, counters)
    assert tuple(s) == SUMMARY_KEYS
    json.dumps(s, allow_nan=False)
    np.testing.assert_allclose(s["rms_enu_m"], np.abs(OFFSET), rtol=0, atol=1e-6)
    assert s["rms_3d_m"] == pytest.approx(float(np.linalg.norm(OFFSET)), abs=1e-6)
    assert s["duration_s"] == 9.0 and s["strategy"] == "regional"
    assert s["pdop_gnss_median"] == pytest.approx(12.5) and s["pdop_aug_median"] == 3.0
    assert (s["uwb_used"], s["uwb_rejected"]) == (5, 0)
    assert s["ugv_path_m"] == pytest.approx(9.0, abs=1e-6)  # 9 steps of 1 m east
    assert (s["waypoints_sent"], s["acks"], s["messages_in"], s["messages_out"]) == (9, 9, 123, 45)
    assert s["rejected"] == {"bad_crc": 2}
    # the link's own numbers win over the record's
    s2 = run_summary(r, RunCounters(waypoints_sent=3, uwb_used=7, uwb_rejected=1, strategy="x"))
    assert (s2["waypoints_sent"], s2["uwb_used"], s2["uwb_rejected"], s2["strategy"]) == (
        3, 7, 1, "x",
    )  # fmt: skip


def test_summary_holds_the_keep_out_on_the_truth():
    """The UGV drives from (-50, 20) 1 m east an epoch past the UAV hovering over (0, 0):
    its true horizontal distance is hypot(50 - k, 20), below 50 m from epoch 5 on (five
    seconds inside a 50 m keep-out), nearest at the last epoch, hypot(41, 20).  Without a
    planned UGV (no radius) there is no violation to count, without the UGV's truth no
    distance."""
    r = _run(ugv_truth=True).build()
    s = run_summary(r, RunCounters(keepout_radius_m=50.0))
    assert s["keepout_radius_m"] == 50.0 and s["keepout_violation_s"] == 5.0
    assert s["ugv_min_distance_m"] == pytest.approx(float(np.hypot(41.0, 20.0)), abs=1e-6)
    assert run_summary(r, RunCounters(keepout_radius_m=40.0))["keepout_violation_s"] == 0.0
    unplanned = run_summary(r, RunCounters())
    assert unplanned["keepout_radius_m"] is None and unplanned["keepout_violation_s"] is None
    no_truth = run_summary(_run().build(), RunCounters(keepout_radius_m=50.0))
    assert no_truth["ugv_min_distance_m"] is None and no_truth["keepout_violation_s"] == 0.0
    json.dumps(s, allow_nan=False)


def test_without_truth_errors_are_null_and_nan():
    r = _run(truth=False).build()
    assert not r.has_truth and np.isnan(r.truth_pos_enu_m).all()
    s = run_summary(r)
    assert s["rms_enu_m"] is None and s["rms_3d_m"] is None
    json.dumps(s, allow_nan=False)


def test_truth_far_from_the_epoch_is_not_matched():
    b = RecordBuilder(FRAME, match_tol_s=0.05)
    b.add(_truth(T0 - 0.2, [0, 0, 0]))
    b.add(_truth(T0 + 1.03, [0, 0, 0]))
    b.add(_sol(T0, 0, [0, 0, 0]))
    b.add(_sol(T0 + 1.0, 1, [0, 0, 0]))
    r = b.build()
    assert np.isnan(r.truth_pos_enu_m[0]).all() and np.isfinite(r.truth_pos_enu_m[1]).all()


def test_commands_without_epoch_join_the_latest_solution_and_others_are_counted():
    b = RecordBuilder()
    b.add(UgvHold(T0))  # before any solution: unmatched
    b.add(_sol(T0, -1, [0, 0, 0]))
    b.add(UgvGoto(T0, FRAME.enu2ecef([5.0, 0, 0])))
    b.add("something else")
    r = b.build()
    assert r.gotos == 1 and r.holds == 0 and b.counts["unmatched"] == 1
    assert r.items["str"] == 1
    # the default frame is at the first solution
    np.testing.assert_allclose(r.pos_enu_m[0], 0.0, atol=1e-6)
    np.testing.assert_allclose(r.ugv_goto_enu_m[0], [5.0, 0, 0], rtol=0, atol=1e-6)


def test_an_empty_run_builds_and_summarises():
    r = RecordBuilder().build()
    assert r.n_epochs == 0 and r.pos_enu_m.shape == (0, 3) and r.sat_az_rad.shape == (0, 0)
    s = run_summary(r)
    assert s["duration_s"] == 0.0 and s["pdop_gnss_median"] is None and s["ugv_path_m"] == 0.0
    json.dumps(s, allow_nan=False)


def test_path_length_ignores_a_parked_ugvs_jitter():
    rng = np.random.default_rng(7)
    track = np.array([30.0, -12.0]) + rng.normal(0.0, 0.08, size=(240, 2))  # 8 cm per axis
    epoch_by_epoch = float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum())
    assert epoch_by_epoch > 20.0
    assert path_length_m(track) < PATH_DEADBAND_M


def test_path_length_of_a_circle_and_of_a_track_with_gaps():
    t = np.linspace(0.0, 2.0 * np.pi, 1001)
    circle = 20.0 * np.column_stack((np.cos(t), np.sin(t)))  # 0.126 m steps
    assert path_length_m(circle) == pytest.approx(2.0 * np.pi * 20.0, abs=0.1)
    line = np.column_stack((np.arange(10.0), np.zeros(10)))
    line[4] = np.nan
    assert path_length_m(line) == pytest.approx(9.0, abs=1e-9)
    assert path_length_m(line[:1]) == 0.0 and path_length_m(np.full((3, 2), np.nan)) == 0.0


@given(arrays(np.float64, st.tuples(st.integers(2, 40), st.just(2)), elements=st.floats(-50, 50)))
@settings(max_examples=200, deadline=None)
def test_path_length_lies_between_the_chord_and_the_epoch_by_epoch_sum(track):
    path = path_length_m(track)
    steps = float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum())
    chord = float(np.linalg.norm(track[-1] - track[0]))
    assert chord - 1e-9 <= path <= steps + 1e-9


def test_pdop_medians_count_the_epochs_without_a_fix_and_say_so():
    """GNSS alone without a fix on three epochs of four (an infinite PDOP): its median is
    "no fix" (null) with the share beside it, never the one finite epoch's 4.0."""
    from coopnav_mav.ui.summary import summary_line

    b = RecordBuilder(FRAME)
    gnss = (math.inf, math.inf, 4.0, math.inf)
    for k, p in enumerate(gnss):
        b.add(_truth(T0 + k, OFFSET))
        b.add(_sol(T0 + k, k, 2 * OFFSET, pdop_gnss=p, pdop_aug=3.0 + k))
    s = run_summary(b.build(), RunCounters(epochs=8))
    assert s["pdop_gnss_median"] is None and s["pdop_gnss_no_fix"] == 0.75
    assert s["pdop_aug_median"] == 4.5 and s["pdop_aug_no_fix"] == 0.0
    assert (s["epochs"], s["epochs_with_solution"], s["availability"]) == (8, 4, 0.5)
    json.dumps(s, allow_nan=False)
    line = summary_line(s)
    assert "4 of 8 epochs with a solution (50 %)" in line
    assert "GNSS alone no fix (no fix on 75 % of epochs)" in line and "with UWB 4.50;" in line
    assert "n/a" not in line and "3D RMS" in line
    two = run_summary(b.build(), RunCounters(epochs=4))
    assert two["availability"] == 1.0  # without counters: the solutions are the epochs
    assert run_summary(b.build())["epochs"] == 4


def test_summary_words_for_what_is_missing():
    from coopnav_mav.ui.summary import pdop_words, rms_words, summary_line

    empty = run_summary(RecordBuilder().build(), RunCounters(epochs=0))
    line = summary_line(empty)
    assert "no epoch" in line and "3D RMS: no solution" in line and "n/a" not in line
    assert rms_words({"rms_3d_m": None, "epochs_with_solution": 5}) == "3D RMS: no truth to score"
    assert pdop_words(3.52, 0.0) == "3.52" and pdop_words(4.1, 0.125) == (
        "4.10 (no fix on 12 % of epochs)")  # fmt: skip
    assert pdop_words(None, None) == "no epoch"
