"""``coopnav experiment uwb-indoor`` on the real indoor data set (tests/data/uwb): the companion
driven through the one feed as any other driver; the lockstep rule of ``drive`` and the
realtime rules of a live companion end the same epochs with the same solutions; the
navigator's range update beats the textbook EKF (filterpy) on data nobody here made."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.feed import CompanionFeed, drive, instants, link_of
from coopnav_mav.core.types import NavSolution
from coopnav_tools import uwb_indoor

from testkit import DATA_DIR

DATA = DATA_DIR / "uwb"


@pytest.fixture(scope="module")
def data():
    d = uwb_indoor.load(DATA)
    return d, uwb_indoor.trilaterate(d.anchor_xy_m[:4], d.range_m[:4])


def _solutions(outs) -> list[NavSolution]:
    return [o for o in outs or () if type(o) is NavSolution]


def test_realtime_and_lockstep_end_the_same_epochs_with_the_same_solutions(data):
    d, start = data
    feed = CompanionFeed(uwb_indoor.companion_config(), record=False)
    evs = uwb_indoor.events(d, feed.companion.frame, start)
    lock = [s for fed in drive(feed, instants(evs)) for s in _solutions(fed.outputs)]
    live = CompanionFeed(uwb_indoor.companion_config(), record=False)
    real = []
    for ev in evs:  # as a live companion gets them: one at a time, no lockstep word
        live.push(link_of(ev), ev)
        for rel in live.releases():
            real += _solutions(live.release(rel))
    for rel in live.releases(flush=True):
        real += _solutions(live.release(rel))
    assert len(lock) == len(real) == len(d.t_s)  # one epoch per range
    assert [s.epoch_seq for s in real] == list(range(len(d.t_s)))
    np.testing.assert_array_equal([s.t_gps_s for s in real], d.t_s)
    for a, b in zip(lock, real, strict=True):
        np.testing.assert_array_equal(a.pos_ecef_m, b.pos_ecef_m)
        np.testing.assert_array_equal(a.pos_cov_enu_m2, b.pos_cov_enu_m2)
    assert live.asm.counters["closed_complete"] == len(d.t_s) - 1  # the last: the flush
    assert feed.errors == live.errors == 0
    # the robot stays on the floor (no vertical acceleration, the anchors' plane)
    up = [feed.companion.frame.ecef2enu(s.pos_ecef_m)[2] for s in lock]
    assert np.max(np.abs(up)) < 1e-3
    # ranges, not satellites, make a solution healthy without a GNSS receiver
    assert all(s.health & NavHealth.UWB_USED for s in lock[:4])
    assert not any(s.health & NavHealth.DEGRADED for s in lock)


def test_the_range_update_beats_the_textbook_ekf_on_real_data():
    res = uwb_indoor.run_indoor(DATA)
    assert res["_est"].shape == (res["ranges"], 2)  # a solution per range
    assert 0 < res["uwb_rejected"] < res["ranges"] // 10 < res["uwb_used"]
    assert res["rms_2d_m"] < res["ekf_rms_2d_m"]
