"""The epoch assembler: however the two links' datagrams interleave, the companion gets
the events in the world's order and each epoch's end right after its last event; the
lockstep rule waits for WAITING on both links; stale and duplicated events are dropped
and counted; a missing UGV closes the epoch at the deadline."""

from __future__ import annotations

import functools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from coopnav_mav.core.companion import EpochEnd
from coopnav_mav.core.epochs import DATA_DEADLINE_S, EpochAssembler, bucket, rank
from coopnav_mav.core.types import (
    AttitudeReport,
    GnssEpoch,
    ImuSample,
    Mission,
    SimStatus,
    StandaloneFix,
    Truth,
    UwbRange,
    VehicleState,
)

UAV_TYPES = (ImuSample, UwbRange)


def _link(ev) -> str:
    if type(ev) in UAV_TYPES:
        return "uav"
    return getattr(ev, "vehicle", getattr(ev, "vehicle", None))


@functools.cache
def _world(n_epochs: int = 4):
    """The world's events, tick by tick (a few epochs of the open-sky scenario)."""
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import World

    w = World(load_scenario("open-sky", seed=3, duration_s=float(n_epochs)), 3)
    ticks = []
    while w.tick < w.n_ticks:
        # the UAV's mission is no event of an instant: the feed gives it to the companion
        # as it comes, the assembler never sees it
        ticks.append([e for e in w.step() if type(e) is not Mission])
    return ticks


def _segments(lockstep: bool):
    """Per epoch: (UAV link items, UGV link items), each in the endpoints' sending order
    (the UAV's range before the UGV's epoch: the simulator sends the UAV link first)."""
    segs, uav = [], []
    for events in _world():
        uav += [e for e in events if _link(e) == "uav"]
        ugv = [e for e in events if _link(e) == "ugv"]
        epoch = next((e for e in events if type(e) is GnssEpoch and e.vehicle == "uav"), None)
        if epoch is not None:
            if lockstep:
                uav.append(SimStatus(epoch.t_gps_s, epoch.epoch_seq, "lockstep", "waiting"))
                ugv.append(SimStatus(epoch.t_gps_s, epoch.epoch_seq, "lockstep", "waiting"))
            segs.append((uav, ugv, epoch))
            uav = []
    return segs


def _drain(asm, out):
    for rel in asm.pop():
        out.extend(rel.events)
        if rel.end is not None:
            out.append(rel.end)


def _check_order(out, world_events, epochs):
    got = [e for e in out if not isinstance(e, EpochEnd)]
    assert [id(e) for e in got] == [id(e) for e in world_events]  # the world's order
    ends = [(i, e) for i, e in enumerate(out) if isinstance(e, EpochEnd)]
    assert [e.epoch_seq for _, e in ends] == [e.epoch_seq for e in epochs]
    for i, end in ends:  # right after its instant, before anything later
        b = bucket(end.t_gps_s)
        assert all(bucket(e.t_gps_s) <= b for e in out[:i] if not isinstance(e, EpochEnd))
        assert all(bucket(e.t_gps_s) > b for e in out[i + 1 :] if not isinstance(e, EpochEnd))


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_lockstep_any_interleaving_gives_the_world_order(data):
    asm, out = EpochAssembler(), []
    world = [e for events in _world() for e in events]
    epochs = []
    for uav, ugv, epoch in _segments(lockstep=True):
        epochs.append(epoch)
        order = data.draw(st.permutations([0] * len(uav) + [1] * len(ugv)))
        it = {0: iter(uav), 1: iter(ugv)}
        for side in order:
            asm.push(("uav", "ugv")[side], next(it[side]))
            _drain(asm, out)
        assert out[-1] == EpochEnd(epoch.t_gps_s, epoch.epoch_seq, "lockstep")  # not before both
    _check_order(out, world, epochs)
    assert asm.lockstep and asm.held == 0


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_realtime_late_ugv_still_gives_the_world_order(data):
    asm, out = EpochAssembler(), []
    world = [e for events in _world() for e in events]
    stream, epochs = [], []
    for uav, ugv, epoch in _segments(lockstep=False):
        epochs.append(epoch)
        stream += [("uav", e) for e in uav]
        # the UGV's epoch comes with a delay of up to 20 IMU samples (0.2 s < the deadline)
        at = len(stream) - 6 + data.draw(st.integers(0, 26))
        stream[at:at] = [("ugv", e) for e in ugv]
    for link, ev in stream:
        asm.push(link, ev)
        _drain(asm, out)
    for rel in asm.flush():
        out.extend(rel.events)
        if rel.end is not None:
            out.append(rel.end)
    _check_order(out, world, epochs)
    assert not asm.lockstep and asm.counters["closed_complete"] >= len(epochs) - 1


def test_the_rank_is_the_worlds_order_within_an_epoch():
    events = next(ev for ev in _world() if len(ev) > 1)
    assert [type(e) for e in events][:5] == [ImuSample, Truth, AttitudeReport, GnssEpoch,
                                             StandaloneFix]  # fmt: skip
    assert [rank(e) for e in events] == sorted(rank(e) for e in events)
    assert isinstance(events[-1], UwbRange) and isinstance(events[-2], VehicleState)


def test_lockstep_waits_for_both_links_and_drops_stale_and_duplicates():
    asm, out = EpochAssembler(), []
    (uav, ugv, epoch), (uav2, ugv2, _e2) = _segments(lockstep=True)[:2]
    for e in uav + ugv[:-1]:  # everything but the UGV's WAITING
        asm.push(_link_of(e, uav), e)
        _drain(asm, out)
    assert not any(isinstance(e, EpochEnd) for e in out)  # the end waits for both WAITINGs
    assert asm.held == 0 and out[-1] is uav[-2]  # but every measurement is fed, the range last
    asm.push("uav", uav[-2])  # the UWB range again
    assert asm.counters["duplicate"] == 1
    asm.push("ugv", ugv[-1])
    _drain(asm, out)
    assert isinstance(out[-1], EpochEnd) and asm.held == 0
    n = len(out)
    again = [x for x in uav + ugv if not isinstance(x, ImuSample | SimStatus)]
    assert len(again) == 9  # truth, attitude, epoch, fix, range; truth, epoch, fix, state
    for e in again:
        asm.push(_link_of(e, uav), e)  # the whole epoch again, late: time going backwards
    _drain(asm, out)
    assert len(out) == n and asm.counters["stale"] == 9
    for e in uav2 + ugv2:  # and the next epoch goes through untouched
        asm.push(_link_of(e, uav2), e)
        _drain(asm, out)
    assert out[-1].epoch_seq == epoch.epoch_seq + 1


def _link_of(e, uav_side) -> str:
    return "uav" if any(e is x for x in uav_side) else "ugv"


def test_realtime_without_the_ugv_closes_at_the_deadline():
    asm, out = EpochAssembler(), []
    segs = _segments(lockstep=False)
    for uav, _ugv, _epoch in segs[:3]:
        for e in uav:
            asm.push("uav", e)
            _drain(asm, out)
    ends = [e for e in out if isinstance(e, EpochEnd)]
    assert [e.reason for e in ends] == ["deadline", "deadline"]  # the third is still open
    first = segs[0][2].t_gps_s
    released_after = [e for e in out[out.index(ends[0]) + 1 :] if not isinstance(e, EpochEnd)]
    assert min(e.t_gps_s for e in released_after) > first  # nothing older came after it
    assert asm.counters["closed_deadline"] == 2
    assert DATA_DEADLINE_S < 1.0


def test_finished_is_seen():
    asm = EpochAssembler()
    asm.push("uav", SimStatus(1.0, 0, "lockstep", "running"))
    assert not asm.finished and not asm.lockstep
    asm.push("ugv", SimStatus(1.0, 0, "lockstep", "finished"))
    assert asm.finished


def test_the_uavs_epoch_goes_to_the_filter_before_the_ugvs_arrives():
    """Its own items arrive in order on the UAV link: the GNSS epoch is fused at once (the
    UGV's epoch is on its way); one of them arriving after it is too late (stale)."""
    asm, out = EpochAssembler(), []
    uav, ugv, epoch = _segments(lockstep=True)[0]
    i_epoch = next(i for i, e in enumerate(uav) if e is epoch)
    truth = uav[i_epoch - 2]
    assert isinstance(truth, Truth) and isinstance(uav[i_epoch - 1], AttitudeReport)
    for e in uav[: i_epoch - 2] + uav[i_epoch - 1 : i_epoch + 1]:  # the truth held back
        asm.push("uav", e)
        _drain(asm, out)
    assert out[-1] is epoch  # released before anything of the UGV's came
    asm.push("uav", truth)  # now late: behind the released epoch
    assert asm.counters["stale"] == 1


def _range(t_gps_s: float, anchor_id: int) -> UwbRange:
    return UwbRange(t_gps_s, 2.0, 0.1, np.array([4.0e6, 3.0e6, 3.9e6]), 0.0, 0.0, anchor_id)


def test_without_gnss_each_range_instant_is_an_epoch():
    """No GNSS receiver and no UGV (indoors): each range's instant is an epoch, numbered from
    0, closed once the UAV's link moves past it (the next range) or at a flush; two anchors'
    ranges of one instant make one epoch, the second not stale; a GNSS epoch opens none."""
    asm, out = EpochAssembler(with_ugv=False, use_gnss=False), []
    second = 0.26 + 0.4 * 0.005  # the same 5 ms bucket as 0.26
    assert bucket(second) == bucket(0.26)
    ranges = [_range(0.13, 105), _range(0.26, 107), _range(second, 108), _range(0.39, 109)]
    for u in ranges:
        asm.push("uav", u)
        _drain(asm, out)
    assert asm.epochs_opened == 3 and asm.last_epoch == (0.39, 2)
    for rel in asm.flush():
        out.extend(rel.events)
        out.append(rel.end)
    ends = [e for e in out if isinstance(e, EpochEnd)]
    assert [(e.epoch_seq, e.reason) for e in ends] == [(0, "complete"), (1, "complete"),
                                                       (2, "deadline")]  # fmt: skip
    assert [e for e in out if not isinstance(e, EpochEnd)] == ranges
    assert out.index(ends[0]) == 1 and out.index(ends[1]) == 4  # each right after its ranges
    assert asm.counters["stale"] == 0
    with_gnss = EpochAssembler(with_ugv=False)
    with_gnss.push("uav", ranges[0])
    assert with_gnss.epochs_opened == 0
