"""coopnav-sim as a real child process over real UDP on 127.0.0.1: both systems, the
ArduPilot-Rover-like UGV, lockstep, robustness, signing, bad input and clean stops."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from contextlib import contextmanager

import numpy as np
import pytest

from coopnav_mav.core import frames, ins
from coopnav_mav.core.types import (
    AttitudeReport,
    GnssEpoch,
    ImuSample,
    SimStatus,
    StandaloneFix,
    Truth,
    UgvGoto,
    UgvHold,
    UwbRange,
    VehicleState,
)
from coopnav_mav.link.codec import Codec, unix_us_from_gps
from coopnav_mav.link.framing import FrameBuilder, FrameParser
from coopnav_mav.link.signing import Verifier
from coopnav_mav.link.tlog import iter_tlog
from coopnav_mav.link.transports import Link
from coopnav_mav.link.ugv import PymavlinkUgvClient, UgvCommandError
from sitl_sim.standin import NullCompanion

from testkit import REPO, free_udp_port, sim_child

pytestmark = pytest.mark.integration

KEY_HEX = "0001f2e3d4c5b6a79800707634320016224200ccff7a0052757374004d4156b3"
READY = ("--set", "ugv.initial_mode=GUIDED", "--set", "ugv.initial_armed=true")
"""The UGV boots ready to drive (a Rover boots in HOLD, disarmed)."""


def sim(*args: str):
    """coopnav-sim as a child with captured text output; always stopped on the way out."""
    return sim_child(*args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _kind(item) -> str:
    return item.get_type() if hasattr(item, "get_type") else type(item).__name__


def _collect(links: dict, until, timeout_s: float) -> dict[str, list]:
    got: dict[str, list] = {k: [] for k in links}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not until(got):
        for name, lk in links.items():
            got[name] += lk.poll(0.01)
    return got


# ------------------------------------------------------------------ both systems, realtime
def test_realtime_serves_uav_and_ugv_with_everything_listed(tmp_path):
    pu, pg = free_udp_port(), free_udp_port()
    tlog, stats = tmp_path / "run.tlog", tmp_path / "stats.json"
    with Link(f"udpin:127.0.0.1:{pu}", sysid=250, compid=191) as ua, Link(
        f"udpin:127.0.0.1:{pg}", sysid=250, compid=191
    ) as ug, sim(
        "--uav", f"udpout:127.0.0.1:{pu}", "--ugv", f"udpout:127.0.0.1:{pg}",
        "--scenario", "open-sky", "--seed", "4", "--duration", "3", "--speed", "3",
        "--tlog", str(tlog), "--stats", str(stats), "--quiet",
    ) as proc:  # fmt: skip

        def finished(g):
            return all(any(isinstance(i, SimStatus) and i.state == "finished" for i in g[k])
                       for k in g)  # fmt: skip

        got = _collect({"uav": ua, "ugv": ug}, finished, 30.0)
        # ask the UGV for what MAVSDK asks for on connecting
        m = ug.codec.m
        for msgid in (m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, m.MAVLINK_MSG_ID_HOME_POSITION):
            ug.send(m.MAVLink_command_long_message(2, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, msgid,
                                                   0, 0, 0, 0, 0, 0))  # fmt: skip
        assert proc.wait(timeout=20) == 0
    uav = Counter(_kind(i) for i in got["uav"])
    ugv = Counter(_kind(i) for i in got["ugv"])
    # What the simulator sends does not depend on pacing: its tlog holds every frame out, one
    # HIL_SENSOR per 10 ms IMU tick of the 3 s run.  What arrives depends on the machine's
    # load (UDP may drop under a busy CPU): each received sample is one of those ticks, in
    # order, none twice, and nearly all of them arrive.
    c = Codec()
    parser = FrameParser(c.crc_extra, counters=c.counters)
    out = Counter((fr.sysid, fr.msgid) for _, f in iter_tlog(tlog) for fr in parser.feed(f))
    assert out[(1, 107)] == 300  # HIL_SENSOR from the UAV: 100 Hz for 3 s
    assert out[(1, 30)] == 3  # ATTITUDE from the UAV: one per GNSS epoch
    assert out[(2, 30)] == 0  # the UGV reports none
    assert 0.9 * 300 <= uav["ImuSample"] <= 300
    for kind in ("HEARTBEAT", "SYSTEM_TIME", "GnssEpoch", "StandaloneFix", "Truth", "UwbRange",
                 "AttitudeReport"):  # fmt: skip
        assert uav[kind] >= 3, kind
    for kind in ("HEARTBEAT", "SYSTEM_TIME", "GnssEpoch", "StandaloneFix", "Truth", "VehicleState"):
        assert ugv[kind] >= 3, kind
    t_imu = np.array([i.t_gps_s for i in got["uav"] if isinstance(i, ImuSample)])
    ticks = (t_imu - t_imu[0]) / 0.01
    np.testing.assert_allclose(ticks, np.round(ticks), rtol=0, atol=2e-4)  # on the 10 ms grid
    assert np.all(np.diff(np.round(ticks)) >= 1) and np.round(ticks[-1]) < 300
    hb_uav = next(i for i in got["uav"] if _kind(i) == "HEARTBEAT")
    hb_ugv = next(i for i in got["ugv"] if _kind(i) == "HEARTBEAT")
    assert (hb_uav.get_srcSystem(), hb_uav.type) == (1, 2)
    assert (hb_ugv.get_srcSystem(), hb_ugv.type, hb_ugv.autopilot) == (2, 10, 3)
    assert hb_ugv.custom_mode == 4 and not hb_ugv.base_mode & 128  # HOLD, disarmed: a Rover's boot
    assert {i.vehicle for i in got["uav"] if isinstance(i, GnssEpoch)} == {"uav"}
    assert {i.vehicle for i in got["uav"] if isinstance(i, Truth)} == {"uav"}
    # ATTITUDE is the autopilot's estimate: within a few AHRS sigmas (0.5 deg tilt, 2 deg
    # heading) of the truth of its epoch, never the truth itself
    truth_at = {round(i.t_gps_s, 2): i for i in got["uav"] if isinstance(i, Truth)}
    att = [i for i in got["uav"] if isinstance(i, AttitudeReport)]
    assert {a.vehicle for a in att} == {"uav"}
    for a in att:
        tr = truth_at[round(a.t_gps_s, 2)]  # time_boot_ms: the epoch's time to 1 ms
        lat, lon, _ = frames.ecef2lla(tr.pos_ecef_m)
        true = ins.euler_from_q_b2e(tr.q_b2e_wxyz, float(lat), float(lon))
        d = np.array([a.roll_rad, a.pitch_rad, a.yaw_rad]) - true
        d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
        assert np.all(np.abs(d[:2]) < np.radians(3.0)) and abs(d[2]) < np.radians(10.0), d
        assert np.any(d != 0.0)
    assert {i.vehicle for i in got["ugv"] if isinstance(i, StandaloneFix)} == {"ugv"}
    vs = [i for i in got["ugv"] if isinstance(i, VehicleState)]
    assert vs[-1].mode == "HOLD" and not vs[-1].armed  # as its heartbeat says
    uwb = [i for i in got["uav"] if isinstance(i, UwbRange)]
    tr_ugv = [i for i in got["ugv"] if isinstance(i, Truth)]
    tr_uav = [i for i in got["uav"] if isinstance(i, Truth)]
    # the beacon is the UGV's own fix (metres from its truth); the range is the real distance
    assert np.linalg.norm(uwb[0].anchor_pos_ecef_m - tr_ugv[0].pos_ecef_m) < 15.0
    true_range = np.linalg.norm(tr_ugv[0].pos_ecef_m - tr_uav[0].pos_ecef_m)
    assert abs(uwb[0].range_m - true_range) < 1.0
    # the run's tlog holds every frame in and out
    st = json.loads(stats.read_text())
    n = sum(
        st["links"][k].get("tx_frames", 0) + st["links"][k].get("rx_frames", 0)
        for k in ("uav", "ugv")
    )
    assert len(list(iter_tlog(tlog))) == n


# ------------------------------------------------------------------ the UGV as a Rover
def _truths(c) -> list[np.ndarray]:
    return [i.pos_ecef_m for i in c.other if isinstance(i, Truth) and i.vehicle == "ugv"]


def _n_truths(c) -> int:
    return len(_truths(c))


def _epochs(c, n: int, timeout_s: float = 10.0) -> None:
    k = _n_truths(c)
    assert c.wait_for(lambda s: _n_truths(s) >= k + n, timeout_s)


class _Companion(PymavlinkUgvClient):
    """A companion as a real one behaves: its HEARTBEAT at 1 Hz whenever it reads the link
    (the UGV, like a Rover with FS_GCS_ENABLE, holds when they stop), unless told not to."""

    heartbeating = True
    last_heartbeat_s = -1e9

    def poll(self, timeout_s: float = 0.0) -> list:
        now = time.monotonic()
        if self.heartbeating and now - self.last_heartbeat_s >= 1.0:
            self.send_heartbeat()
            self.last_heartbeat_s = now
        return super().poll(timeout_s)


@contextmanager
def _rover(seed: int, speed: float, *extra: str):
    """coopnav-sim listening for its UGV's companion, and that companion (keeping every
    item it receives in ``other``)."""
    pg = free_udp_port()
    with sim(
        "--uav", f"udpout:127.0.0.1:{free_udp_port()}", "--ugv", f"udpin:127.0.0.1:{pg}",
        "--scenario", "open-sky", "--seed", str(seed), "--duration", "600",
        "--speed", str(speed), "--quiet", *extra,
    ) as proc:  # fmt: skip
        c = _Companion(f"udpout:127.0.0.1:{pg}")
        c.other = []
        try:
            yield proc, c
            assert proc.poll() is None
        finally:
            c.close()


def test_ugv_modes_arming_targets_and_persistence_like_ardupilot():
    with _rover(seed=2, speed=5) as (_proc, c):
        _drive_the_rover(c)


def _drive_the_rover(c: PymavlinkUgvClient) -> None:
    m = c.m
    assert c.wait_heartbeat(10)
    assert c.wait_for(lambda s: s.state is not None and _n_truths(s) >= 1, 10)
    here = frames.LocalFrame.at_ecef(_truths(c)[-1])
    target = here.enu2ecef([12.0, 5.0, 0.0])

    # HOLD: guided targets are ignored, with a STATUSTEXT
    c.set_mode("HOLD")
    assert c.wait_for(lambda s: s.mode == "HOLD", 5)
    c.goto(UgvGoto(0.0, target))
    _epochs(c, 2)
    assert any("not in GUIDED" in t for t in c.statustexts)
    # disarmed in GUIDED: ignored too
    c.arm(False)
    c.set_mode("GUIDED")
    assert c.wait_for(lambda s: s.mode == "GUIDED" and s.armed is False, 5)
    c.goto(UgvGoto(0.0, target))
    _epochs(c, 2)
    assert any("not armed" in t for t in c.statustexts)
    p_still = _truths(c)[-1]
    assert np.linalg.norm(_truths(c)[-2] - p_still) < 1e-6  # it did not move

    # SET_MODE (the message) is acknowledged as ArduPilot does, with command = its id
    c.link.send(m.MAVLink_set_mode_message(2, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4))
    assert c._wait_ack(m.MAVLINK_MSG_ID_SET_MODE, 3.0) == m.MAV_RESULT_ACCEPTED
    assert c.wait_for(lambda s: s.mode == "HOLD", 5)

    # armed, DO_REPOSITION from HOLD with CHANGE_MODE: GUIDED and driving, <= 1 m/epoch,
    # on that one command (a Rover keeps a GUIDED position target until it is reached)
    c.arm(True)
    assert c.reposition(target) == m.MAV_RESULT_ACCEPTED
    assert c.wait_for(lambda s: s.mode == "GUIDED", 5)
    n0 = _n_truths(c)
    _epochs(c, 6)
    steps = np.linalg.norm(np.diff(np.array(_truths(c)[n0:]), axis=0), axis=1)
    assert steps.max() <= 1.0 + 1e-6 and steps.max() > 0.99
    d0 = np.linalg.norm(_truths(c)[n0] - target)
    assert np.linalg.norm(_truths(c)[-1] - target) < d0 - 3.0
    tgt_rep = c.state.target_pos_ecef_m  # POSITION_TARGET_GLOBAL_INT
    assert tgt_rep is not None and np.linalg.norm(tgt_rep - target) < 0.05

    # no more commands: it arrives within the tolerance in its own (reported) frame, holds
    def arrived(s) -> bool:
        d = here.ecef2enu(s.state.pos_ecef_m)[:2] - here.ecef2enu(target)[:2]
        return bool(np.linalg.norm(d) <= 0.5 + 0.02)  # arrive_tol_m + the wire's rounding

    assert c.wait_for(arrived, 10)
    _epochs(c, 4)
    last = np.array(_truths(c)[-3:])
    assert np.linalg.norm(last[-1] - last[0]) < 1e-6
    assert c.mode == "GUIDED"

    # SET_POSITION_TARGET_LOCAL_NED relative to home (the start): drives there
    mask_pos = 0b0000_1101_1111_1000
    before = _truths(c)[-1]
    for _ in range(3):
        c.link.send(m.MAVLink_set_position_target_local_ned_message(
            0, 2, 1, m.MAV_FRAME_LOCAL_NED, mask_pos, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
        _epochs(c, 1)
    assert np.linalg.norm(_truths(c)[-1] - before) > 1.5
    # a velocity-only setpoint is refused with a STATUSTEXT; unknown commands are NAKed
    c.link.send(m.MAVLink_set_position_target_local_ned_message(
        0, 2, 1, m.MAV_FRAME_LOCAL_NED, 0b0000_1101_1100_0111, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    assert c.wait_for(lambda s: any("not supported" in t for t in s.statustexts), 5)
    assert c.command_long(m.MAV_CMD_NAV_TAKEOFF) == m.MAV_RESULT_UNSUPPORTED
    # what GCSs ask on connecting: parameters and the (empty) mission
    c.link.send(m.MAVLink_param_request_list_message(2, 1))
    c.link.send(m.MAVLink_mission_request_list_message(2, 1, 0))
    assert c.wait_for(lambda s: {"PARAM_VALUE", "MISSION_COUNT"} <= {_kind(i) for i in s.other}, 5)
    count = next(i for i in c.other if _kind(i) == "MISSION_COUNT")
    assert count.count == 0


def test_ugv_gcs_failsafe_like_ardupilot():
    """The companion's heartbeats stop: FS_GCS_TIMEOUT + FS_TIMEOUT (5 + 1.5 s of wall
    clock) after the last one the UGV is in HOLD with STATUSTEXT "GCS Failsafe" and its
    target cleared; heartbeats back: "GCS Failsafe Cleared", still HOLD; GUIDED again: it
    stays until it is given a new target."""
    with _rover(3, 2, *READY) as (_proc, c):
        assert c.wait_heartbeat(10)
        assert c.wait_for(lambda s: s.state is not None and _n_truths(s) >= 1, 10)
        assert c.mode == "GUIDED" and c.armed
        here = frames.LocalFrame.at_ecef(c.state.pos_ecef_m)
        c.goto(UgvGoto(0.0, here.enu2ecef([0.0, 300.0, 0.0])))  # far: still driving
        _epochs(c, 3)
        assert np.linalg.norm(_truths(c)[-1] - _truths(c)[-2]) > 0.99

        c.heartbeating = False
        last_hb = c.last_heartbeat_s
        assert c.wait_for(lambda s: "GCS Failsafe" in s.statustexts, 5 + 1.5 + 3.0)
        fired_after_s = time.monotonic() - last_hb
        assert 5 + 1.5 <= fired_after_s <= 5 + 1.5 + 2.0  # not before, nor much after
        assert c.wait_for(lambda s: s.mode == "HOLD", 2)
        _epochs(c, 3)
        still = np.array(_truths(c)[-3:])
        assert np.linalg.norm(still[-1] - still[0]) < 1e-6

        c.heartbeating = True  # the link is back; a Rover stays in HOLD
        assert c.wait_for(lambda s: "GCS Failsafe Cleared" in s.statustexts, 5)
        _epochs(c, 3)
        assert c.mode == "HOLD"
        c.set_mode("GUIDED")  # re-commanded: GUIDED, but the target was cleared
        assert c.wait_for(lambda s: s.mode == "GUIDED", 3)
        n0 = _n_truths(c)
        _epochs(c, 3)
        assert np.linalg.norm(_truths(c)[-1] - _truths(c)[n0 - 1]) < 1e-6
        c.goto(UgvGoto(0.0, here.enu2ecef([0.0, 300.0, 0.0])))
        _epochs(c, 3)
        assert np.linalg.norm(_truths(c)[-1] - _truths(c)[-2]) > 0.99
        assert list(c.statustexts).count("GCS Failsafe") == 1


# ------------------------------------------------------------------ lockstep
def _lockstep_run(seed: int, duration_s: float, policy, tmp_path, timeout="10", answer_until=None):
    pu, pg = free_udp_port(), free_udp_port()
    ua = Link(f"udpin:127.0.0.1:{pu}", sysid=250, compid=191)
    ug = Link(f"udpin:127.0.0.1:{pg}", sysid=250, compid=191)
    comp = NullCompanion(ua, ug, policy)
    try:
        with sim(
            "--uav", f"udpout:127.0.0.1:{pu}", "--ugv", f"udpout:127.0.0.1:{pg}",
            "--clock", "lockstep", "--seed", str(seed), "--duration", str(duration_s),
            "--scenario", "open-sky", "--lockstep-timeout", timeout, *READY,
        ) as proc:  # fmt: skip
            deadline = time.monotonic() + 120
            while proc.poll() is None and time.monotonic() < deadline:
                if answer_until is not None and comp.answered >= answer_until:
                    comp.policy = None
                    comp.uav_link.poll(0.05)  # keep reading, stop answering
                    continue
                comp.step(0.05)
            rc = proc.wait(timeout=10)
            err = proc.stderr.read()
    finally:
        ua.close()
        ug.close()
    return rc, err, comp


class _GotoPolicy:
    """Drive 40 m east of the UGV's first reported position, holding every 5th epoch."""

    def __init__(self):
        self.target = None

    def __call__(self, k, t, state):
        if state is None:
            return UgvHold(t, k)
        if self.target is None:
            f = frames.LocalFrame.at_ecef(state.pos_ecef_m)
            self.target = f.enu2ecef([40.0, 0.0, 0.0])
        return UgvHold(t, k) if k % 5 == 4 else UgvGoto(t, self.target, k)


def test_lockstep_is_deterministic_and_matches_the_in_process_world(tmp_path):
    runs = [_lockstep_run(11, 12, _GotoPolicy(), tmp_path) for _ in range(2)]
    for rc, err, comp in runs:
        assert rc == 0, err
        assert comp.finished and comp.answered == 11
    streams = []
    for _, _, comp in runs:
        truths = np.array(
            [i.pos_ecef_m for n, i in comp.received if isinstance(i, Truth) and n == "ugv"]
        )
        pr = np.concatenate([i.pseudorange_m for n, i in comp.received
                             if isinstance(i, GnssEpoch) and i.vehicle == "uav"])  # fmt: skip
        imu = np.array([i.f_b_mps2 for _, i in comp.received if isinstance(i, ImuSample)])
        streams.append((truths, pr, imu))
    for a, b in zip(streams[0], streams[1], strict=True):
        np.testing.assert_array_equal(a, b)
    truths = streams[0][0]
    assert np.linalg.norm(truths[-1] - truths[0]) > 5.0  # it did drive

    # the same run in-process: the world answered by the same policy at the same epochs
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import World

    w = World(load_scenario("open-sky", seed=11, duration_s=12.0), 11)
    pol = _GotoPolicy()
    codec = Codec()
    truths_ip, state = [], None
    for _ in range(w.n_ticks):
        evs = w.step()
        for e in evs:
            if isinstance(e, Truth) and e.vehicle == "ugv":
                truths_ip.append(e.pos_ecef_m)
            if isinstance(e, VehicleState):
                state = _through_the_wire(codec, e)
        ep = next((e for e in evs if isinstance(e, GnssEpoch) and e.vehicle == "uav"), None)
        if ep is not None:
            cmd = pol(ep.epoch_seq, ep.t_gps_s, state)
            if isinstance(cmd, UgvGoto):  # the target as the UGV decodes it (1e-7 deg grid)
                cmd = UgvGoto(cmd.t_gps_s, _target_through_the_wire(codec, cmd), cmd.epoch_seq)
            w.command(cmd)
    np.testing.assert_allclose(np.array(truths_ip), truths, rtol=0, atol=1e-6)


def _through_the_wire(codec, e):
    """A VehicleState as the companion sees it (GLOBAL_POSITION_INT precision)."""
    c = Codec(boot_t_gps_s=codec.boot_t_gps_s)
    p = FrameParser(c.crc_extra, counters=c.counters)
    b = FrameBuilder(2, 1)
    st = c.m.MAVLink_system_time_message(unix_us_from_gps(e.t_gps_s), c.boot_ms(e.t_gps_s))
    for fr in p.feed(b.build(*c.encode_message(st))):
        c.decode(fr)
    out = [x for part in c.encode(e) for fr in p.feed(b.build(*part)) for x in c.decode(fr)]
    return next(x for x in out if isinstance(x, VehicleState))


def _target_through_the_wire(codec, cmd):
    (part,) = codec.encode(cmd)
    (fr,) = FrameParser(codec.crc_extra).feed(FrameBuilder(250, 191).build(*part))
    msg = codec.message(fr)
    return frames.lla2ecef(
        math.radians(msg.lat_int * 1e-7), math.radians(msg.lon_int * 1e-7), msg.alt
    )


def test_lockstep_companion_vanishing_is_one_line_and_exit_3(tmp_path):
    rc, err, comp = _lockstep_run(5, 30, None, tmp_path, timeout="1", answer_until=2)
    assert rc == 3
    first = err.strip().splitlines()[0]
    assert "lockstep" in first and "GNSS epoch 3" in first and "Traceback" not in err
    assert comp.answered == 2


def test_lockstep_without_companion_exits_3():
    with sim(
        "--uav", f"udpout:127.0.0.1:{free_udp_port()}", "--ugv", f"udpout:127.0.0.1:{free_udp_port()}",
        "--clock", "lockstep", "--startup-timeout", "1", "--quiet",
    ) as proc:  # fmt: skip
        assert proc.wait(timeout=30) == 3
        err = proc.stderr.read()
    assert err.count("\n") == 1 and "no companion" in err


# ------------------------------------------------------------------ robustness
def _bad_datagrams(c: Codec, rng) -> list[bytes]:
    m = c.m
    b = FrameBuilder(250, 191)
    # an "arm" (it is armed already): whatever of it survives must change nothing
    good = b.build(*c.encode_message(m.MAVLink_command_long_message(
        2, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)))  # fmt: skip
    flipped = []
    for _k in range(20):
        f = bytearray(good)
        bit = int(rng.integers(0, 8 * len(f)))
        f[bit // 8] ^= 1 << (bit % 8)
        flipped.append(bytes(f))
    unknown = bytearray(good)
    unknown[7:10] = (0x11, 0x22, 0x33)
    nan_target = b.build(*c.encode_message(m.MAVLink_set_position_target_global_int_message(
        0, 2, 1, 5, 0b0000_1101_1111_1000, 370000000, -1220000000, math.nan, 0, 0, 0, 0, 0, 0, 0, 0)))  # fmt: skip
    bad_lat = b.build(*c.encode_message(m.MAVLink_set_position_target_global_int_message(
        0, 2, 1, 5, 0b0000_1101_1111_1000, 1_900_000_000, 0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0)))  # fmt: skip
    nan_repo = b.build(*c.encode_message(m.MAVLink_command_int_message(
        2, 1, 0, m.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, 0, 370000000, -1220000000, math.inf)))  # fmt: skip
    nan_nav = bytearray(b.build(*c.encode_message(m.MAVLink_coopnav_nav_solution_message(
        1.3e9, math.nan, 0, 0, 0, 0, 0, 0, [1] * 6, 0, 1, 1, 0, 0, 1, 0, 1))))  # fmt: skip
    garbage = [rng.bytes(int(rng.integers(1, 280))) for _ in range(30)]
    return [
        *garbage, good[:7], good[:-4], good + good[:9], *flipped, bytes(unknown),
        nan_target, bad_lat, nan_repo, bytes(nan_nav), b"", b"\xfd" * 300,
    ]  # fmt: skip


def test_garbage_truncated_flipped_unknown_and_bad_values_are_dropped(tmp_path):
    pu, pg = free_udp_port(), free_udp_port()
    stats = tmp_path / "stats.json"
    rng = np.random.default_rng(9)
    with sim(
        "--uav", f"udpin:127.0.0.1:{pu}", "--ugv", f"udpin:127.0.0.1:{pg}", "--scenario", "open-sky",
        "--duration", "60", "--speed", "4", "--stats", str(stats), "--quiet", *READY,
    ) as proc, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:  # fmt: skip
        c = PymavlinkUgvClient(f"udpout:127.0.0.1:{pg}")
        c.other = []
        try:
            assert c.wait_heartbeat(10)
            assert c.wait_for(lambda s: _n_truths(s) >= 1, 10)
            start = _truths(c)[-1]
            bad = _bad_datagrams(c.link.codec, rng)
            for port in (pu, pg):
                for d in bad:
                    raw.sendto(d, ("127.0.0.1", port))
            _epochs(c, 3)
            assert proc.poll() is None  # still running ...
            hb = c.heartbeats
            assert c.wait_for(lambda s: s.heartbeats > hb, 5)  # ... and serving
            # none of the bad commands disarmed or moved it
            assert c.armed is True
            assert np.linalg.norm(_truths(c)[-1] - start) < 1e-6
        finally:
            c.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    st = json.loads(stats.read_text())["links"]
    for name in ("uav", "ugv"):
        cnt = st[name]
        assert cnt.get("bad_prefix", 0) >= 20, (name, cnt)
        assert cnt.get("bad_crc", 0) >= 10, (name, cnt)
        assert cnt.get("truncated", 0) >= 2, (name, cnt)
        assert cnt.get("unknown_id", 0) >= 1, (name, cnt)
    assert st["uav"].get("nonfinite", 0) >= 1  # the NaN NAV_SOLUTION
    ugv = st["ugv"]
    assert ugv.get("cmd_out_of_range", 0) >= 1 and ugv.get("cmd_invalid", 0) >= 1


# ------------------------------------------------------------------ signing
@pytest.mark.slow  # about 6 s
def test_signing_is_enforced_when_a_key_is_set(tmp_path):
    pg = free_udp_port()
    stats = tmp_path / "stats.json"
    key = bytes.fromhex(KEY_HEX)
    keyfile = tmp_path / "key.hex"
    keyfile.write_text(KEY_HEX)
    with sim(
        "--uav", f"udpout:127.0.0.1:{free_udp_port()}", "--ugv", f"udpin:127.0.0.1:{pg}",
        "--scenario", "open-sky", "--duration", "60", "--speed", "4",
        "--signing-key", str(keyfile), "--stats", str(stats), "--quiet", *READY,
    ) as proc:  # fmt: skip
        plain = PymavlinkUgvClient(f"udpout:127.0.0.1:{pg}", sysid=251)
        wrong = PymavlinkUgvClient(f"udpout:127.0.0.1:{pg}", sysid=252, signing_key=bytes(32))
        good = PymavlinkUgvClient(f"udpout:127.0.0.1:{pg}", sysid=253, signing_key=key)
        try:
            for c in (plain, good):
                assert c.wait_heartbeat(10)  # our unsigned heartbeat is allowed in
            wrong.send_heartbeat()  # (it cannot verify what the sim sends: other key)
            # what the sim sends is signed with the key
            v = Verifier(key)
            frs = []
            good.link.parser.verifier = None
            assert good.wait_for(lambda s: s.heartbeats >= 2, 5)
            for _ in range(20):
                frs += good.link.recv_frames()
                time.sleep(0.02)
            assert frs and all(f.signed for f in frs)
            assert all(v.check(f.raw, f.msgid, f.sysid, f.compid) is None for f in frs)
            good.link.parser.verifier = Verifier(key)
            for c in (plain, wrong):
                with pytest.raises(UgvCommandError):
                    c.arm(False, timeout_s=0.4)
            _epochs_plain(good, 1)
            assert good.armed is True  # neither disarmed it
            good.arm(False)  # signed: accepted
            assert good.wait_for(lambda s: s.armed is False, 5)
            # a recorded signed command replayed is rejected
            m = good.m
            cmd = good.link.builder.build(*good.link.codec.encode_message(
                m.MAVLink_command_long_message(2, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)))  # fmt: skip
            good.link.send_raw(cmd)
            assert good.wait_for(lambda s: s.armed is True, 5)
            good.arm(False)
            assert good.wait_for(lambda s: s.armed is False, 5)
            good.link.send_raw(cmd)  # the old "arm": must not arm it again
            _epochs_plain(good, 3)
            assert good.armed is False
        finally:
            for c in (plain, wrong, good):
                c.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    ugv = json.loads(stats.read_text())["links"]["ugv"]
    assert ugv.get("unsigned", 0) >= 1 and ugv.get("bad_signature", 0) >= 1
    assert ugv.get("replay", 0) >= 1


def _epochs_plain(c, n):
    k = c.heartbeats
    assert c.wait_for(lambda s: s.heartbeats >= k + n, 10)


# ------------------------------------------------------------------ bad input, signals
@pytest.mark.parametrize(
    "args",
    [
        ["--uav", "udpout:127.0.0.1:1", "--ugv", "udpout:127.0.0.1:2", "--bogus"],
        ["--uav", "udpfoo:127.0.0.1:1", "--ugv", "udpout:127.0.0.1:2"],
        ["--uav", "udpout:127.0.0.1:1", "--ugv", "udpout:127.0.0.1"],
        ["--uav", "udpout:127.0.0.1:1", "--ugv", "udpout:127.0.0.1:2", "--scenario", "nowhere"],
        ["--uav", "udpout:127.0.0.1:1", "--ugv", "udpout:127.0.0.1:2", "--signing-key", "12ab"],
        ["--uav", "udpout:127.0.0.1:1", "--ugv", "udpout:127.0.0.1:2", "--speed", "-1"],
        ["--uav", "udpout:127.0.0.1:1", "--ugv", "udpout:127.0.0.1:2", "--clock", "fast"],
        ["--ugv", "udpout:127.0.0.1:2"],
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, capsys):
    from sitl_sim.mavsim import main

    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("coopnav-sim: ")


def test_bad_input_as_a_child_process():
    p = subprocess.run(
        [sys.executable, "-m", "sitl_sim", "--uav", "udpout:127.0.0.1:1", "--ugv", "nonsense"],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "bad connection string" in p.stderr


def test_port_in_use_is_exit_2():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        from sitl_sim.mavsim import main

        assert main(["--uav", f"tcpin:127.0.0.1:{port}", "--ugv", "udpout:127.0.0.1:9"]) == 2


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signals_stop_cleanly_with_the_tlog_flushed(sig, tmp_path):
    pu = free_udp_port()
    tlog = tmp_path / "t.tlog"
    with Link(f"udpin:127.0.0.1:{pu}", sysid=250) as ua, sim(
        "--uav", f"udpout:127.0.0.1:{pu}", "--ugv", f"udpout:127.0.0.1:{free_udp_port()}",
        "--scenario", "open-sky", "--duration", "600", "--tlog", str(tlog),
    ) as proc:  # fmt: skip
        got = _collect({"uav": ua}, lambda g: len(g["uav"]) >= 150, 30)
        assert len(got["uav"]) >= 150
        proc.send_signal(sig)
        assert proc.wait(timeout=10) == 0
        err = proc.stderr.read()
    assert "Traceback" not in err and "stopped at" in err
    recs = list(iter_tlog(tlog))
    c = Codec()
    p = FrameParser(c.crc_extra, counters=c.counters)
    n_frames = sum(len(p.feed(f)) for _, f in recs)
    assert n_frames == len(recs) >= 150 and not c.counters
    assert os.path.getsize(tlog) == sum(8 + len(f) for _, f in recs)  # nothing torn
