"""tlog: MAVProxy's format, readable by pymavlink, and readable after a SIGKILL."""

from __future__ import annotations

import signal
import sys
import time

import numpy as np
import pytest

from coopnav_mav.core.types import ImuSample
from coopnav_mav.link.codec import Codec, unix_us_from_gps
from coopnav_mav.link.framing import FrameBuilder
from coopnav_mav.link.messages import EpochAck
from coopnav_mav.link.tlog import TlogWriter, iter_tlog

from testkit import DATA_DIR, child

MAVLINK_DATA = DATA_DIR / "mavlink"
T0 = 2200 * 604800.0


def _frames(n):
    c = Codec()
    b = FrameBuilder(1, 1)
    imu = (ImuSample(T0 + 0.01 * k, 0.01, np.array([0, 0, -9.8]), np.zeros(3)) for k in range(n))
    return [b.build(*c.encode(e)[0]) for e in imu]


def test_records_are_big_endian_microseconds_plus_frame(tmp_path):
    frames = _frames(3)
    with TlogWriter(tmp_path / "a.tlog") as w:
        for k, f in enumerate(frames):
            w.write(f, t_unix_us=1_600_000_000_000_000 + k)
    raw = (tmp_path / "a.tlog").read_bytes()
    assert raw[:8] == (1_600_000_000_000_000).to_bytes(8, "big")
    assert raw[8 : 8 + len(frames[0])] == frames[0]
    assert list(iter_tlog(tmp_path / "a.tlog")) == [
        (1_600_000_000_000_000 + k, f) for k, f in enumerate(frames)
    ]


def test_pymavlink_reads_our_tlog(tmp_path):
    from pymavlink import mavutil

    frames = _frames(5)
    with TlogWriter(tmp_path / "b.tlog") as w:
        for f in frames:
            w.write(f)
    log = mavutil.mavlink_connection(str(tmp_path / "b.tlog"))
    got = []
    while (m := log.recv_match(type="HIL_SENSOR")) is not None:
        got.append(m.time_usec)
    assert got == [unix_us_from_gps(T0 + 0.01 * k) for k in range(5)]


def test_real_tlog_records_iterate_completely():
    recs = list(iter_tlog(MAVLINK_DATA / "uavlogviewer_vtol_sitl.tlog"))
    assert len(recs) == 23894
    ts = np.array([t for t, _ in recs])
    assert np.all(np.diff(ts) >= 0)
    assert ts[-1] - ts[0] == pytest.approx(208e6, abs=1.5e6)  # 14:06:02-14:09:30


def test_torn_last_record_ends_iteration(tmp_path):
    frames = _frames(4)
    with TlogWriter(tmp_path / "c.tlog") as w:
        for f in frames:
            w.write(f)
    p = tmp_path / "c.tlog"
    p.write_bytes(p.read_bytes()[:-7])
    assert [f for _, f in iter_tlog(p)] == frames[:3]


_WRITER = """
import sys, time
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameBuilder
from coopnav_mav.link.messages import EpochAck
from coopnav_mav.link.tlog import TlogWriter
c = Codec(); b = FrameBuilder(250, 191)
w = TlogWriter(sys.argv[1], flush_interval_s=0.5)
k = 0
while True:
    w.write(b.build(*c.encode(EpochAck(1.3e9, k, "hold"))[0]))
    k += 1
    time.sleep(0.002)
"""


@pytest.mark.integration
def test_sigkilled_writer_leaves_a_readable_log(tmp_path):
    path = tmp_path / "killed.tlog"
    with child([sys.executable, "-c", _WRITER, str(path)]) as writer:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            if path.exists() and path.stat().st_size > 2000:
                break
            time.sleep(0.05)
        writer.send_signal(signal.SIGKILL)
        writer.wait(timeout=10)
    c = Codec()
    from coopnav_mav.link.framing import FrameParser

    p = FrameParser(c.crc_extra, counters=c.counters)
    seqs = [c.decode(fr)[0].epoch_seq for _, f in iter_tlog(path) for fr in p.feed(f)]
    assert len(seqs) > 10
    assert seqs == list(range(len(seqs)))  # every record complete and in order
    assert not c.counters


def test_write_after_close_is_ignored(tmp_path):
    w = TlogWriter(tmp_path / "d.tlog")
    w.close()
    c = Codec()
    w.write(FrameBuilder(1, 1).build(*c.encode(EpochAck(T0, 0, "hold"))[0]))
    w.close()
    assert (tmp_path / "d.tlog").read_bytes() == b""
