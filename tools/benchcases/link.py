"""Link benchmarks.

* ``link_encode_decode``: one simulated second of UAV traffic (100 HIL_SENSOR, a raw GNSS
  epoch of 12 satellites, GPS_RAW_INT, RANGING_BEACON, COOPNAV_TRUTH: 116 frames) through our
  codec: dataclass -> payload -> signed-off frame -> parsed and checked frame -> validated
  dataclass.  ``link_encode_decode_pymavlink`` is the same 116 messages through bare
  pymavlink (message object -> ``pack`` -> ``parse_buffer``), in the same run; frames per
  second = 116 / median.  Goal: ours >= 0.8x pymavlink.
* ``sim_realtime_jitter``: a real ``coopnav-sim --clock realtime`` child sending HIL_SENSOR
  at 100 Hz over UDP; each call receives 200 consecutive HIL_SENSOR datagrams and prints the
  period jitter ``|dt - 10 ms|`` (p50/p99/max) to stderr.  The timed duration is the time for
  200 periods (2.0 s when the pacing is right).  Goal: p99 <= 2 ms.
"""

from __future__ import annotations

import atexit
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from coopnav_mav.link.transports import free_udp_port

N_JITTER_PERIODS = 200
LAST_JITTER: dict[str, float] = {}


def _one_second_of_traffic():
    from coopnav_mav.core.types import GnssEpoch, ImuSample, StandaloneFix, Truth, UwbRange

    rng = np.random.default_rng(0)
    t0 = 2200 * 604800.0 + 1000.0
    ev: list = [
        ImuSample(t0 + 0.01 * k, 0.01, rng.normal(0, 1, 3) + (0, 0, -9.8), rng.normal(0, 0.01, 3))
        for k in range(1, 101)
    ]
    n = 12
    sat = rng.normal(size=(n, 3))
    sat *= 2.66e7 / np.linalg.norm(sat, axis=1)[:, None]
    from coopnav_mav.core.frames import lla2ecef

    rx = lla2ecef(0.69, -1.39, 300.0)
    ev.append(
        GnssEpoch(
            t0 + 1.0, "uav", 1000, tuple(f"G{i + 1:02d}" for i in range(n)),
            rng.uniform(2e7, 2.5e7, n), rng.uniform(-1e8, 1e8, n), rng.uniform(-4e3, 4e3, n),
            rng.uniform(30, 48, n), np.full(n, 0.19029367), np.ones(n, bool), np.zeros(n, bool),
            sat, rng.uniform(-3e3, 3e3, (n, 3)), rng.uniform(-1e5, 1e5, n),
        )
    )  # fmt: skip
    ev.append(StandaloneFix(t0 + 1.0, "uav", 3, rx, np.zeros(3), 1e3, 2.0, 1.2, 1.6, 3.0, 5.0))
    ev.append(UwbRange(t0 + 1.0, 80.0, 0.05, rx + (50.0, 50.0, 0.0), 1.0, 2.0))
    ev.append(Truth(t0 + 1.0, "uav", rx, np.zeros(3), np.array([1.0, 0, 0, 0])))
    return ev


def _ours():
    from coopnav_mav.link.codec import Codec
    from coopnav_mav.link.framing import FrameBuilder, FrameParser

    events = _one_second_of_traffic()
    enc, dec = Codec(), Codec()
    builder = FrameBuilder(1, 1)
    parser = FrameParser(dec.crc_extra, counters=dec.counters)

    def run():
        dec.reset()  # same state every call (the IMU stream restarts)
        out = []
        for e in events:
            for part in enc.encode(e):
                for fr in parser.feed(builder.build(*part)):
                    out.extend(dec.decode(fr))
        assert len(out) == len(events), dec.counters  # every event came back
        return out

    return run


def _pymavlink():
    from coopnav_mav.link.codec import Codec

    codec = Codec()
    m = codec.m
    # the very same messages, as pymavlink message objects' constructor arguments
    specs = []
    for e in _one_second_of_traffic():
        for msgid, _crc, payload in codec.encode(e):
            cls = m.mavlink_map[msgid]
            msg = m.MAVLink(None).decode(_frame(codec, msgid, payload))
            specs.append((cls, [getattr(msg, f) for f in cls.fieldnames]))
    tx = m.MAVLink(None, srcSystem=1, srcComponent=1)
    rx = m.MAVLink(None)
    rx.robust_parsing = True

    def run():
        out = []
        for cls, args in specs:
            buf = cls(*args).pack(tx)
            tx.seq = (tx.seq + 1) & 0xFF
            out.extend(rx.parse_buffer(buf) or ())
        assert len(out) == len(specs)
        return out

    return run


def _frame(codec, msgid, payload) -> bytearray:
    from coopnav_mav.link.framing import FrameBuilder

    return bytearray(FrameBuilder(1, 1).build(msgid, codec.crc_extra[msgid], payload))


def _jitter():
    repo = Path(__file__).resolve().parents[2]
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(5.0)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_sim", "--uav", f"udpout:127.0.0.1:{port}",
         "--ugv", f"udpout:127.0.0.1:{free_udp_port()}", "--clock", "realtime",
         "--duration", "3600", "--quiet"],
        cwd=repo, stderr=subprocess.DEVNULL,
    )  # fmt: skip

    def stop():
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        sock.close()

    atexit.register(stop)
    hil = 107  # HIL_SENSOR

    def arrivals(n):
        ts = []
        while len(ts) < n:
            data = sock.recv(4096)
            if len(data) > 10 and data[0] == 0xFD and data[7] | data[8] << 8 | data[9] << 16 == hil:
                ts.append(time.perf_counter_ns())
        return np.array(ts)

    arrivals(50)  # warm-up: the child is up and paced

    def run():
        dt_ms = np.diff(arrivals(N_JITTER_PERIODS + 1)) * 1e-6
        dev = np.abs(dt_ms - 10.0)
        LAST_JITTER.update(
            p50_ms=float(np.percentile(dev, 50)),
            p99_ms=float(np.percentile(dev, 99)),
            max_ms=float(dev.max()),
            mean_period_ms=float(dt_ms.mean()),
        )
        print(
            f"sim_realtime_jitter: |period - 10 ms| p50 {LAST_JITTER['p50_ms']:.3f} ms, "
            f"p99 {LAST_JITTER['p99_ms']:.3f} ms, max {LAST_JITTER['max_ms']:.3f} ms "
            f"over {N_JITTER_PERIODS} periods (mean period {LAST_JITTER['mean_period_ms']:.3f} ms)",
            file=sys.stderr,
        )
        return LAST_JITTER

    return run


CASES = {
    "link_encode_decode": _ours,
    "link_encode_decode_pymavlink": _pymavlink,
    "sim_realtime_jitter": _jitter,
}
REPEATS = {"sim_realtime_jitter": 3}
