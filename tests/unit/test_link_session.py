"""The receive session: IMU intervals, boot-time offsets, the UGV's mode and target, and a
reset that lets a second log replay exactly like the first."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav_mav.core import frames
from coopnav_mav.core.types import GnssEpoch, ImuSample, VehicleState
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.convert import unix_us_from_gps
from coopnav_mav.link.framing import FrameBuilder, FrameParser
from coopnav_mav.link.session import ReceiveSession

T0 = 2200 * 604800.0 + 500.0
ORIGIN = frames.LocalFrame(np.radians(39.63), np.radians(-79.95), 300.0)


def test_imu_interval_first_nominal_then_measured_and_stale_refused():
    s = ReceiveSession(imu_dt_s=0.01)
    assert s.imu_interval(1, T0) == 0.01  # first sample: the nominal interval
    assert s.imu_interval(1, T0 + 0.02) == pytest.approx(0.02, abs=1e-6)  # f64 at 1e9 s
    assert s.imu_interval(1, T0 + 0.02) is None  # not newer: stale
    assert s.imu_interval(1, T0 + 5.0) == 0.01  # a gap: nominal again
    assert s.imu_interval(2, T0) == 0.01  # another sender has its own stream


def test_boot_time_mode_and_target_are_per_sender_and_reset_forgets_them():
    s = ReceiveSession()
    assert s.t_from_boot_ms(2, 1000) is None
    s.set_time_ref(2, unix_us_from_gps(T0), 4000)
    assert s.t_from_boot_ms(2, 5000) == pytest.approx(T0 + 1.0, abs=1e-6)
    assert s.t_from_boot_ms(3, 5000) is None
    s.set_time_ref(3, 0, 10)  # UNIX time unknown: no reference
    assert s.t_from_boot_ms(3, 5000) is None
    s.modes[2] = ("GUIDED", True)
    s.targets[2] = np.ones(3)
    assert s.mode(2) == ("GUIDED", True) and s.mode(3) == ("HOLD", False)
    s.counters["x"] += 1
    s.reset()
    assert (s.t_from_boot_ms(2, 5000), s.mode(2), s.target(2)) == (None, ("HOLD", False), None)
    assert s.counters["x"] == 1  # counters outlive a reset


def _log(c: Codec) -> list[bytes]:
    """One short UGV log: SYSTEM_TIME, a Rover HEARTBEAT, IMU, a GNSS epoch, its state."""
    b = FrameBuilder(2, 1)
    m = c.m
    msgs = [
        m.MAVLink_system_time_message(unix_us_from_gps(T0), c.boot_ms(T0)),
        m.MAVLink_heartbeat_message(10, 3, 1 | 128, 15, 4, 3),  # GUIDED, armed
    ]
    parts = [c.encode_message(x) for x in msgs]
    for k in range(3):
        parts += c.encode(ImuSample(T0 + 0.01 * k, 0.01, np.zeros(3), np.zeros(3), "ugv"))
    n = 3
    sat = np.tile([2.0e7, 1.0e7, 1.2e7], (n, 1))
    ep = GnssEpoch(T0, "ugv", 9, ("G01", "E02", "C03"), np.full(n, 2.2e7), np.zeros(n),
                   np.zeros(n), np.full(n, 40.0), np.full(n, 0.19), np.ones(n, bool),
                   np.zeros(n, bool), sat, np.zeros((n, 3)), np.zeros(n))  # fmt: skip
    parts += c.encode(ep)
    tgt = ORIGIN.enu2ecef([5.0, 5.0, 0.5])
    parts += c.encode(VehicleState(T0, "ugv", ORIGIN.enu2ecef([1, 2, 0.5]), np.zeros(3),
                                   "GUIDED", True, tgt))  # fmt: skip
    return [b.build(*p) for p in parts]


def _replay(c: Codec, log: list[bytes]) -> list:
    p = FrameParser(c.crc_extra, counters=c.counters)
    return [type(x).__name__ for raw in log for fr in p.feed(raw) for x in c.decode(fr)]


def test_a_second_log_replays_like_the_first_after_reset():
    c = Codec(boot_t_gps_s=T0 - 100.0)
    log = _log(c)
    first = _replay(c, log)
    assert first.count("ImuSample") == 3 and first.count("GnssEpoch") == 1
    assert first[-1] == "VehicleState" and not c.counters
    again = _replay(c, log)  # the same streams again without a reset: stale IMU
    assert again.count("ImuSample") == 0 and c.counters["out_of_range"] == 3
    c.reset()
    assert _replay(c, log) == first


def test_reset_drops_a_half_assembled_epoch():
    c = Codec()
    log = _log(c)
    p = FrameParser(c.crc_extra, counters=c.counters)
    header_and_one = log[5:7]  # COOPNAV_GNSS_EPOCH and its first OBS
    for raw in header_and_one:
        for fr in p.feed(raw):
            assert c.decode(fr) == []
    assert len(c.session.epochs) == 1
    c.reset()
    assert not c.session.epochs
    for fr in p.feed(log[7]):  # the rest of that epoch no longer fits anything
        assert c.decode(fr) == []
    assert c.counters["epoch_mismatch"] == 1 and "incomplete_epoch" not in c.counters
