"""The companion app against a real coopnav-sim child over real UDP on 127.0.0.1.

* equivalence: a seeded lockstep run over UDP gives the very solutions of the same run
  in-process through the wire's rounding;
* robustness: garbled, truncated, unknown, NaN, out-of-range, duplicated,
  reordered and backward-in-time datagrams from the vehicle's address are dropped and
  counted and change nothing; datagrams from another address are dropped and never
  answered; with a signing key only signed telemetry is taken and everything sent is
  signed; a lost UAV link coasts (stale, DEGRADED, no GPS_INPUT) (a lost UGV link:
  test_app_rover.py);
* the MAVSDK backend drives the UGV through the lockstep handshake;
* the dashboard renders the live run without changing a number.
"""

from __future__ import annotations

import io
import math
import random
import socket
import time

import numpy as np
import pytest
from rich.console import Console

from coopnav_mav.app.config import companion_config
from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.types import ImuSample, NavSolution
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameBuilder, FrameParser
from coopnav_mav.link.tlog import iter_tlog

from appkit import UdpProxy, app_thread, inprocess_run, sim_args, wait_until
from testkit import sim_child

pytestmark = pytest.mark.integration

# seed 7, the demo's: its UGV drives from the start (on seed 4 it first backs out of the
# keep-out the estimate's uncertainty inflates)
SCENARIO, SEED, DURATION_S = "building", 7, 30
KEY_HEX = "0001f2e3d4c5b6a79800707634320016224200ccff7a0052757374004d4156b3"
SIM = ("--scenario", SCENARIO, "--seed", str(SEED), "--duration", str(DURATION_S))
WIRE_M = 1e-6


def _solutions(outputs) -> list[NavSolution]:
    return [o for o in outputs if isinstance(o, NavSolution)]


@pytest.fixture(scope="module")
def reference():
    """The run in-process through the wire's encoding and decoding (appkit.inprocess_run)."""
    from sitl_sim.scenario import load_scenario

    sc = load_scenario(SCENARIO, seed=SEED, duration_s=float(DURATION_S))
    return _solutions(inprocess_run(sc, SEED, companion_config()))


def _lockstep(app, pu, pg, *extra, timeout_s=60.0):
    with sim_child(*sim_args(pu, pg, *SIM, "--clock", "lockstep", *extra)) as proc:
        assert wait_until(lambda: app.asm.finished, timeout_s), "the run did not finish"
        assert proc.wait(timeout=10) == 0


def _same(udp: list[NavSolution], ref: list[NavSolution]) -> float:
    assert [s.epoch_seq for s in udp] == [s.epoch_seq for s in ref]
    d = max(float(np.abs(a.pos_ecef_m - b.pos_ecef_m).max()) for a, b in zip(udp, ref, strict=True))
    assert d <= WIRE_M
    return d


# ---------------------------------------------------------------------- equivalence
def test_lockstep_over_udp_equals_the_run_in_process(reference):
    """The UDP run (with the dashboard drawing from its thread) gives the in-process run's
    solutions: the assembler hands the companion the world's order, the wire's rounding
    is the same on both sides (the in-process run goes through the same codecs)."""
    buf = io.StringIO()
    console = Console(file=buf, width=120, force_terminal=True, color_system=None)
    with app_thread(console=console) as (app, pu, pg):
        _lockstep(app, pu, pg)
    udp = _solutions(app.outputs)
    assert len(udp) >= DURATION_S - 2
    assert _same(udp, reference) == 0.0  # not just close: the same numbers
    assert app.asm.counters["closed_lockstep"] == DURATION_S
    s = app.summary
    # the UGV holds while the keep-out cannot be sure of the UAV (its first seconds here)
    assert s["rejected"] == {} and s["waypoints_sent"] >= 5
    assert s["ugv_path_m"] > 5.0 and s["uwb_used"] >= DURATION_S - 5
    assert app.companion.mission is not None  # downloaded before the first epoch
    c = app.sup.counters
    assert c["target_unconfirmed"] == 0 and c["target_resent"] == 0
    assert c["target_confirmed"] >= c["waypoints_sent"] - 1  # the last one: no epoch after it
    assert app.dashboard.frames >= 1 and app.dashboard.last_error is None
    text = buf.getvalue()
    assert "Satellites" in text and "GUIDED" in text


def test_the_wire_rounding_is_what_the_reference_matches(reference):
    """Fed the world's own values (no wire), the same run differs by more than 1e-6 m:
    the wire rounds (HIL_SENSOR float32, degE7 positions, mm ranges, float32 heights),
    so the comparison above is of like with like, not of a run with itself."""
    from coopnav_mav.core.feed import CompanionFeed, drive
    from coopnav_mav.core.types import UgvGoto, UgvHold
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import World

    sc = load_scenario(SCENARIO, seed=SEED, duration_s=float(DURATION_S))
    w, feed, raw = World(sc, SEED), CompanionFeed(companion_config()), []
    for ep in drive(feed, (w.step() for _ in range(w.n_ticks))):
        raw += ep.outputs
        for o in ep.outputs:
            if isinstance(o, UgvGoto | UgvHold):
                w.command(o)
    raw = _solutions(raw)
    d = max(
        float(np.abs(a.pos_ecef_m - b.pos_ecef_m).max())
        for a, b in zip(raw, reference, strict=True)
    )
    assert d > WIRE_M


# ---------------------------------------------------------------------- robustness
def _chaos_tap(seed: int = 7):
    """Each of the vehicle's datagrams, plus now and then: itself again, an old one (time
    going backwards), a garbled, a truncated copy, random bytes, an unknown id, and
    frames of a valid CRC with NaN or impossible values."""
    rng = random.Random(seed)
    history: list[bytes] = []
    c = Codec()
    b = FrameBuilder(1, 1)
    m = c.m
    nan_imu = ImuSample(1.3e9, 0.01, np.array([np.nan, 0.0, -9.8]), np.zeros(3))
    huge_imu = ImuSample(1.3e9, 0.01, np.array([1e6, 0.0, -9.8]), np.zeros(3))
    bad_fix = m.MAVLink_gps_raw_int_message(10**15, 3, 950_000_000, 0, 0, 100, 100, 0, 0, 8)
    junk = [
        b.build(*c.encode(nan_imu)[0]),
        b.build(*c.encode(huge_imu)[0]),
        b.build(*c.encode_message(bad_fix)),
        b.build(9999, 0, b"\x01\x02\x03"),  # an id no dialect has (valid framing)
    ]
    counts: dict[str, int] = {}

    def tap(data: bytes) -> list[bytes]:
        out = [data]
        history.append(data)
        del history[:-200]
        r = rng.random()
        kind = None
        if r < 0.08:
            out.append(data)
            kind = "duplicate"
        elif r < 0.12 and len(history) > 60:
            out.append(history[-rng.randint(30, 60)])
            kind = "old"
        elif r < 0.16:
            g = bytearray(data)
            g[rng.randrange(10, len(g))] ^= 0x5A
            out.append(bytes(g))
            kind = "garbled"
        elif r < 0.19:
            out.append(data[: max(3, len(data) // 2)])
            kind = "truncated"
        elif r < 0.21:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randint(1, 60))))
            kind = "random"
        elif r < 0.25:
            out.append(junk[rng.randrange(len(junk))])
            kind = "junk"
        if kind:
            counts[kind] = counts.get(kind, 0) + 1
        return out

    tap.counts = counts
    return tap


def test_bad_datagrams_are_dropped_counted_and_change_nothing(reference):
    spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    spoof.bind(("127.0.0.1", 0))
    spoof.setblocking(False)
    tap = _chaos_tap()
    with app_thread() as (app, pu, pg):
        proxy = UdpProxy(pu, tap=tap)
        vehicle_port = proxy.back.getsockname()[1]
        try:
            fake = FrameBuilder(1, 1)  # "the UAV", from another address
            c = Codec()
            hb = c.encode_message(c.m.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3))
            with sim_child(*sim_args(proxy.port, pg, *SIM, "--clock", "lockstep")) as proc:
                # once the link has locked onto the vehicle, a spoofer sends as "the UAV"
                assert wait_until(lambda: app.uav_link.peer_addr is not None, 20)
                while not app.asm.finished and proc.poll() is None:
                    spoof.sendto(fake.build(*hb), ("127.0.0.1", pu))
                    time.sleep(0.02)
                assert proc.wait(timeout=10) == 0
        finally:
            proxy.close()
    assert all(tap.counts.get(k, 0) >= 3 for k in ("duplicate", "old", "garbled", "junk")), (
        tap.counts
    )
    _same(_solutions(app.outputs), reference)  # everything bad was dropped, nothing else
    rej = app.summary["rejected"]
    for reason in ("bad_crc", "unknown_id", "nonfinite", "out_of_range", "duplicate",
                   "foreign_address"):  # fmt: skip
        assert rej.get(reason, 0) >= 1, (reason, rej)
    assert rej.get("truncated", 0) + rej.get("bad_prefix", 0) >= 1
    assert app.uav_link.peer_addr[1] == vehicle_port  # still locked on the vehicle
    with pytest.raises(BlockingIOError):
        spoof.recv(4096)  # nothing was ever sent to the spoofer
    spoof.close()


def test_signing_everything_sent_is_signed_and_unsigned_telemetry_is_refused(reference, tmp_path):
    from coopnav_mav.link.signing import parse_key

    unsigned = FrameBuilder(1, 1)
    c = Codec()
    parser = FrameParser(c.crc_extra)

    def tap(data: bytes) -> list[bytes]:
        out = [data]
        for fr in parser.feed(data):
            if fr.msgid == 107:  # HIL_SENSOR: an unsigned and a forged copy
                out.append(unsigned.build(fr.msgid, c.crc_extra[fr.msgid], fr.payload))
                forged = bytearray(data)
                forged[-1] ^= 0xFF
                out.append(bytes(forged))
        return out

    tlog = tmp_path / "app.tlog"
    with app_thread(signing_key=parse_key(KEY_HEX), tlog=str(tlog)) as (app, pu, pg):
        proxy = UdpProxy(pu, tap=tap)
        try:
            _lockstep(app, proxy.port, pg, "--signing-key", KEY_HEX)
        finally:
            proxy.close()
    _same(_solutions(app.outputs), reference)
    rej = app.summary["rejected"]
    assert rej.get("unsigned", 0) > 1000 and rej.get("bad_signature", 0) > 1000
    out = [raw for _t, raw in iter_tlog(tlog) if raw[5] == 250]  # frames from the companion
    assert len(out) > 2 * DURATION_S and all(raw[2] & 0x01 for raw in out)  # all signed


def test_without_the_key_the_companion_takes_nothing(tmp_path):
    from coopnav_mav.link.signing import parse_key

    with app_thread(signing_key=parse_key(KEY_HEX)) as (app, pu, pg):
        with sim_child(*sim_args(pu, pg, *SIM, "--speed", "4")):
            assert wait_until(lambda: app.uav_link.counters["unsigned"] > 200, 20)
        assert app.epochs == 0 and app.companion.last_solution is None


def _tlog_solutions(path) -> list[tuple[float, NavSolution]]:
    c = Codec()
    p = FrameParser(c.crc_extra, counters=c.counters)
    out = []
    for t_us, raw in iter_tlog(path):
        for fr in p.feed(raw):
            if fr.sysid == 250:
                out += [(t_us * 1e-6, i) for i in c.decode(fr) if isinstance(i, NavSolution)]
    return out


@pytest.mark.slow
def test_lost_uav_link_coasts_stale_and_recovers(tmp_path):
    """The UAV's datagrams stop for 4 s: the app coasts (a DEGRADED solution a second,
    no GPS_INPUT, the dashboard's stale flag) and goes on when they come back, GPS_INPUT
    at 10 Hz again."""
    sim_tlog = tmp_path / "sim.tlog"
    console = Console(file=io.StringIO(), width=120, force_terminal=True, color_system=None)
    with app_thread(outputs=("gps-input",), console=console) as (app, pu, pg):
        proxy = UdpProxy(pu)
        try:
            with sim_child(*sim_args(proxy.port, pg, "--scenario", "open-sky", "--seed", "3",
                                     "--duration", "120", "--speed", "2", "--tlog", str(sim_tlog))):  # fmt: skip
                assert wait_until(lambda: app.navout.counters["gps-input"] >= 3, 30)
                proxy.cut_up = True
                t_cut = time.time()
                assert wait_until(lambda: app.uav_lost, 5)
                # three sent: the simulator, a busy process, has received two by the time
                # the link comes back (the tlog stamps what it received, and when)
                assert wait_until(lambda: app.counters["coasting_solutions"] >= 3, 6)
                view = app.dashboard.view  # what the loop handed the dashboard
                assert view.health.stale and "coasting" in view.status
                n_gps = app.navout.counters["gps-input"]
                proxy.cut_up = False
                t_back = time.time()
                # three epochs of it: 10 Hz
                assert wait_until(lambda: app.navout.counters["gps-input"] >= n_gps + 30, 15)
        finally:
            proxy.close()
    assert app.counters["uav_link_lost"] == 1 and app.counters["uav_link_restored"] == 1
    sols = _tlog_solutions(sim_tlog)
    during = [s for t, s in sols if t_cut + 0.5 < t < t_back]
    after = [s for t, s in sols if t > t_back]
    assert len(during) >= 2
    assert all(s.health & NavHealth.DEGRADED and not s.health & NavHealth.GNSS_OK for s in during)
    assert sum(not s.health & NavHealth.DEGRADED for s in after) >= 3  # flying on it again
    # the coasting sigma grows
    sig = [math.sqrt(s.pos_cov_enu_m2[0, 0]) for s in during]
    assert sig == sorted(sig) and sig[-1] > sig[0]
    c = Codec()
    p = FrameParser(c.crc_extra)
    gps_in = [t * 1e-6 for t, raw in iter_tlog(sim_tlog) for fr in p.feed(raw) if fr.msgid == 232]
    assert gps_in and not any(t_cut + 0.5 < t < t_back for t in gps_in)  # none while coasting


# ---------------------------------------------------------------------- MAVSDK
def test_mavsdk_backend_drives_the_ugv_through_the_handshake(tmp_path):
    sim_tlog = tmp_path / "sim.tlog"
    with app_thread(ugv_backend="mavsdk") as (app, pu, pg):
        # seed 0: its UGV starts 112 m out, where the keep-out lets it drive at once (seed
        # 4's, 79 m out, first backs out of it)
        with sim_child(*sim_args(pu, pg, "--scenario", SCENARIO, "--seed", "0",
                                 "--duration", "20", "--clock", "lockstep",
                                 "--tlog", str(sim_tlog))) as proc:  # fmt: skip
            assert wait_until(lambda: app.asm.finished, 60)
            assert proc.wait(timeout=10) == 0
    assert app.sup.waypoints_sent >= 5 and app.summary["ugv_path_m"] > 3.0
    c = Codec()
    p = FrameParser(c.crc_extra)
    msgs = [c.message(fr) for _t, raw in iter_tlog(sim_tlog) for fr in p.feed(raw)
            if fr.sysid == 250]  # fmt: skip
    reposition = [m for m in msgs if m.get_type() == "COMMAND_INT" and m.command == 192]
    assert len(reposition) >= app.sup.waypoints_sent  # MAVSDK's goto_location: DO_REPOSITION
    assert app.sup.acks >= len(reposition)
