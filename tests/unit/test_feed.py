"""The companion's one feed: ``drive`` ends one epoch per UAV GNSS epoch, with its instant's
events in; the same events arriving interleaved on two links as a live run gets them end
the same epochs with the same solutions (the assembler's rule, not the driver's); the UGV
``absent`` is not listened to (a fixed anchor is); the simulator's truth is kept for scoring and never reaches
the companion."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav_mav.core.companion import CompanionConfig
from coopnav_mav.core.feed import CompanionFeed, drive, instants, link_of
from coopnav_mav.core.types import (
    GnssEpoch,
    ImuSample,
    NavSolution,
    SimStatus,
    Truth,
    UwbRange,
    VehicleState,
)
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate

from testkit import nav_config

DURATION_S = 12.0


@pytest.fixture(scope="module")
def world():
    sc = load_scenario("building", seed=2, duration_s=DURATION_S)
    return sc, list(instants(generate(sc, 2, DURATION_S).events()))


def _feed(sc, role="parked"):
    return CompanionFeed(CompanionConfig(nav=nav_config(sc), ugv_role=role), record=False)


def _solutions(outs) -> list[NavSolution]:
    return [o for o in outs if type(o) is NavSolution]


def test_drive_ends_one_epoch_per_uav_epoch_with_its_instant_in(world):
    sc, inst = world
    epochs = [e for g in inst for e in g if type(e) is GnssEpoch and e.vehicle == "uav"]
    fed = list(drive(_feed(sc), inst))
    assert [f.end.epoch_seq for f in fed] == [e.epoch_seq for e in epochs]
    assert [f.end.t_gps_s for f in fed] == [e.t_gps_s for e in epochs]
    assert all(f.end.reason == "lockstep" for f in fed)
    # the instant's range went in before its end: the solution of that epoch used it
    sols = [s for f in fed for s in _solutions(f.outputs)]
    assert len(sols) == len(fed) and all(s.health & 4 for s in sols[1:])  # UWB_USED


def test_the_links_interleaved_as_a_live_run_gets_them_end_the_same_epochs(world):
    """The UAV's link first, each UGV item late (after the UAV's WAITING): the assembler puts
    them back in the world's order and ends each epoch once both links said so."""
    sc, inst = world
    ref = [s for f in drive(_feed(sc), inst) for s in _solutions(f.outputs)]
    feed = _feed(sc)
    got = []
    for events in inst:
        late = [e for e in events if link_of(e) == "ugv"]
        for e in events:
            if link_of(e) == "uav":
                feed.push("uav", e)
        ep = next((e for e in events if type(e) is GnssEpoch and e.vehicle == "uav"), None)
        if ep is not None:
            feed.push("uav", SimStatus(ep.t_gps_s, ep.epoch_seq, "lockstep", "waiting"))
        for rel in feed.releases():  # the UAV's word alone ends nothing
            assert rel.end is None
            feed.release(rel)
        for e in late:
            feed.push("ugv", e)
        if ep is not None:
            feed.push("ugv", SimStatus(ep.t_gps_s, ep.epoch_seq, "lockstep", "waiting"))
        for rel in feed.releases():
            got += _solutions(feed.release(rel) or [])
    assert len(got) == len(ref)
    for a, b in zip(got, ref, strict=True):
        assert a.epoch_seq == b.epoch_seq
        np.testing.assert_array_equal(a.pos_ecef_m, b.pos_ecef_m)
        np.testing.assert_array_equal(a.pos_cov_enu_m2, b.pos_cov_enu_m2)


def test_an_absent_ugv_is_not_listened_to(world):
    sc, inst = world
    feed = CompanionFeed(CompanionConfig(nav=nav_config(sc, use_uwb=False), ugv_role="absent"))
    fed = list(drive(feed, inst))
    assert fed and feed.companion.ugv is None and feed.companion.nav.counters["uwb"] == 0
    rec = feed.record.build()
    assert rec.n_epochs == len([f for f in fed if f.outputs])
    assert "VehicleState" not in rec.items and "UwbRange" not in rec.items
    assert "ugv" not in feed.truth
    # the same run's planner status says nothing is planned
    assert {o.strategy for f in fed for o in f.outputs if hasattr(o, "strategy")} == {"none"}


def test_an_absent_ugvs_radio_is_not_heard_but_a_fixed_anchor_is():
    """``absent`` drops the UGV's radio's ranges (its ``anchor_ids``); a surveyed anchor's
    (no UGV's) are the UAV's data whatever the role."""
    feed = CompanionFeed(CompanionConfig(ugv_role="absent"), record=False)
    anchor = np.array([4.0e6, 3.0e6, 3.9e6])
    for k, anchor_id in enumerate((2, 105)):
        feed.push("uav", UwbRange(1.0 + k, 5.0, 0.1, anchor, 0.0, 0.0, anchor_id))
    for rel in feed.releases(flush=True):
        feed.release(rel)
    assert feed.companion.nav.counters["uwb"] == 1


def test_truth_is_kept_for_scoring_and_never_reaches_the_companion(world):
    sc, inst = world
    feed = _feed(sc)
    seen = []
    feed.companion.nav.on_event = lambda ev, f=feed.companion.nav.on_event: (seen.append(ev), f(ev))
    list(drive(feed, inst))
    assert seen and not any(type(e) is Truth for e in seen)
    assert {type(e) for e in seen} >= {ImuSample, GnssEpoch, UwbRange, VehicleState}
    last = [e for g in inst for e in g if type(e) is Truth and e.vehicle == "uav"][-1]
    assert feed.truth["uav"] is last


def test_the_truth_near_a_solution_is_its_own_time_not_the_newest(world):
    sc, inst = world
    feed = _feed(sc)
    sols = [s for ep in drive(feed, inst) for s in _solutions(ep.outputs)]
    truths = [e for g in inst for e in g if type(e) is Truth and e.vehicle == "uav"]
    assert feed.truth_near("uav", truths[-1].t_gps_s) is truths[-1]
    # the one before the newest, as a lockstep run's view sees it: the next truth already in
    before = truths[-2]
    assert feed.truth_near("uav", before.t_gps_s) is before
    assert sols and abs(feed.truth_near("uav", sols[-1].t_gps_s).t_gps_s - sols[-1].t_gps_s) < 1e-6
    assert feed.truth_near("ugv_none", 0.0) is None
