"""MAVSDK 4 (the native binding: ``mavsdk.Mavsdk``, plugins under ``mavsdk.plugins``)
discovers, arms and drives the simulated UGV as it would an ArduPilot Rover; one
``goto_location`` brings it to the point."""

from __future__ import annotations

import json
import math
import subprocess
import time
from contextlib import contextmanager

import numpy as np
import pytest

mavsdk = pytest.importorskip("mavsdk")

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Offboard, PositionGlobalYaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

from coopnav_mav.core import frames  # noqa: E402
from coopnav_mav.core.types import Truth, UgvGoto, VehicleState  # noqa: E402
from coopnav_mav.link.codec import Codec  # noqa: E402
from coopnav_mav.link.framing import FrameParser  # noqa: E402
from coopnav_mav.link.tlog import iter_tlog  # noqa: E402
from coopnav_mav.link.ugv import MavsdkUgvClient  # noqa: E402

from testkit import free_udp_port, sim_child  # noqa: E402

pytestmark = pytest.mark.integration

M_PER_DEG = 111_320.0
ARRIVE_TOL_M = 0.5  # the scenario's ugv.arrive_tol_m
WIRE_M = 0.02  # GLOBAL_POSITION_INT's 1e-7 deg, and M_PER_DEG's approximation over 20 m
MAV_CMD_DO_REPOSITION = 192


def _until(pred, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return False


def _has_position(tel) -> bool:
    lat = tel.position().latitude_deg
    return math.isfinite(lat) and lat != 0.0  # NaN until GLOBAL_POSITION_INT arrives


def _north_east_m(p0, p1) -> tuple[float, float]:
    n = (p1.latitude_deg - p0.latitude_deg) * M_PER_DEG
    e = (p1.longitude_deg - p0.longitude_deg) * M_PER_DEG * math.cos(math.radians(p0.latitude_deg))
    return n, e


@pytest.fixture
def sim_ugv(tmp_path):
    """coopnav-sim sending its UGV to a MAVSDK listening port (udpout -> udpin://); every
    frame in and out recorded in ``tmp_path / "sim.tlog"``."""
    port = free_udp_port()
    stats = tmp_path / "stats.json"
    with sim_child(
        "--uav", f"udpout:127.0.0.1:{free_udp_port()}", "--ugv", f"udpout:127.0.0.1:{port}",
        "--scenario", "open-sky", "--seed", "6", "--duration", "300", "--speed", "4",
        "--stats", str(stats), "--quiet", "--tlog", str(tmp_path / "sim.tlog"),
        stderr=subprocess.PIPE,
    ) as proc:  # fmt: skip
        yield port, proc, stats


@contextmanager
def _gcs(port: int):
    """MAVSDK as a ground station on ``udpin://port``: the UGV discovered in HOLD and
    disarmed (a Rover's boot), its position in, armed.  Yields (system, telemetry, action)."""
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    with Mavsdk(cfg) as sdk:
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(15.0)
        assert system is not None, "MAVSDK did not discover the UGV"
        tel = Telemetry(system)
        assert _until(lambda: _has_position(tel), 10)
        assert tel.flight_mode() == FlightMode.HOLD and not tel.armed()
        act = Action(system)
        act.arm()
        assert _until(tel.armed, 5)
        yield system, tel, act


def test_mavsdk_discovers_arms_and_drives_the_sim_ugv(sim_ugv):
    port, proc, stats = sim_ugv
    with _gcs(port) as (system, tel, act):
        act.disarm()
        assert _until(lambda: not tel.armed(), 5)
        act.arm()
        assert _until(tel.armed, 5)

        # goto_location: DO_SET_MODE(GUIDED) + DO_REPOSITION, as on ArduPilot
        p0 = tel.position()
        act.goto_location(p0.latitude_deg + 30 / M_PER_DEG, p0.longitude_deg,
                          p0.absolute_altitude_m, 0.0)  # fmt: skip
        assert _until(lambda: _north_east_m(p0, tel.position())[0] > 2.0, 10)
        assert tel.flight_mode() == FlightMode.OFFBOARD  # MAVSDK's name for Rover GUIDED

        # Offboard: SET_POSITION_TARGET_GLOBAL_INT streamed at 20 Hz
        off = Offboard(system)
        p1 = tel.position()
        east = p1.longitude_deg + 30 / (M_PER_DEG * math.cos(math.radians(p1.latitude_deg)))
        off.set_position_global(PositionGlobalYaw(
            p1.latitude_deg, east, p1.absolute_altitude_m, 0.0,
            PositionGlobalYaw.AltitudeType.AMSL))  # fmt: skip
        off.start()
        assert _until(lambda: _north_east_m(p1, tel.position())[1] > 2.0, 10)
        off.stop()
        act.hold()
        assert _until(lambda: tel.flight_mode() == FlightMode.HOLD, 5)
    assert proc.poll() is None
    proc.terminate()
    proc.wait(timeout=10)
    st = json.loads(stats.read_text())
    assert st["ugv"]["mode"] == "HOLD" and st["ugv"]["armed"] is True
    assert st["links"]["ugv"].get("rx_frames", 0) > 20


def test_mavsdk_backend_of_the_ugv_client(sim_ugv):
    port, proc, _ = sim_ugv
    client = MavsdkUgvClient(f"udpin://127.0.0.1:{port}", timeout_s=15.0)
    try:
        assert _until(lambda: _has_position(client.telemetry), 10)
        p0 = client.position_ecef_m()
        from coopnav_mav.core import frames

        f = frames.LocalFrame.at_ecef(p0)
        client.arm(True)
        client.goto(UgvGoto(0.0, f.enu2ecef([0.0, -25.0, 0.0])))
        assert _until(lambda: f.ecef2enu(client.position_ecef_m())[1] < -2.0, 10)
    finally:
        client.close()


def _decode_tlog(path) -> tuple[list, list]:
    """Every frame of a tlog decoded: (the core's dataclasses, pymavlink messages)."""
    c = Codec()
    p = FrameParser(c.crc_extra, counters=c.counters)
    items, msgs = [], []
    for _, raw in iter_tlog(path):
        for fr in p.feed(raw):
            items += c.decode(fr)
            msg = c.message(fr)
            if msg is not None:
                msgs.append(msg)
    return items, msgs


def test_one_goto_location_brings_the_ugv_there_and_it_holds(sim_ugv, tmp_path):
    """One ``goto_location`` 20 m north (it moved the UGV 3.1 m in 12 s when the
    simulator dropped targets after 3 s).  The UGV arrives within arrive_tol_m in its own
    reported frame and holds there, in GUIDED, with no further command."""
    port, proc, _ = sim_ugv
    with _gcs(port) as (_system, tel, act):
        p0 = tel.position()
        lat_t = p0.latitude_deg + 20 / M_PER_DEG
        act.goto_location(lat_t, p0.longitude_deg, p0.absolute_altitude_m, 0.0)

        def miss_m() -> float:
            p = tel.position()
            n = (lat_t - p.latitude_deg) * M_PER_DEG
            e = (p0.longitude_deg - p.longitude_deg) * M_PER_DEG * math.cos(math.radians(lat_t))
            return math.hypot(n, e)

        assert _until(lambda: miss_m() <= ARRIVE_TOL_M + WIRE_M, 20)  # 20 m at 1 m/epoch, x4
        time.sleep(3.0)  # 12 more epochs, nothing sent but MAVSDK's heartbeats
        assert tel.flight_mode() == FlightMode.OFFBOARD and tel.armed()  # still GUIDED
    proc.terminate()
    proc.wait(timeout=10)
    items, msgs = _decode_tlog(tmp_path / "sim.tlog")
    from_gcs = [m for m in msgs if m.get_srcSystem() != 2]
    assert sum(m.get_type() == "COMMAND_INT" and m.command == MAV_CMD_DO_REPOSITION
               for m in from_gcs) == 1  # fmt: skip
    assert not any(m.get_type().startswith("SET_POSITION_TARGET") for m in from_gcs)
    truth = [i for i in items if isinstance(i, Truth) and i.vehicle == "ugv"]
    est = {i.t_gps_s: i.pos_ecef_m for i in items if isinstance(i, VehicleState)}
    here = frames.LocalFrame.at_ecef(truth[0].pos_ecef_m)
    enu = np.array([here.ecef2enu(i.pos_ecef_m) for i in truth])
    moving = np.flatnonzero(np.linalg.norm(np.diff(enu[:, :2], axis=0), axis=1) > 0)
    assert len(moving) >= 18 and len(enu) - moving[-1] >= 12  # drove, then held >= 12 epochs
    assert enu[-1][1] - enu[0][1] == pytest.approx(20.0, abs=4.0)  # north, by its own fix
    # where it stopped, its estimate was within the tolerance of the target
    at_rest = est[min(est, key=lambda t: abs(t - truth[moving[-1] + 1].t_gps_s))]
    target = frames.lla2ecef(math.radians(lat_t), math.radians(p0.longitude_deg), 0.0)
    miss = frames.LocalFrame.at_ecef(target).ecef2enu(at_rest)
    assert math.hypot(miss[0], miss[1]) <= ARRIVE_TOL_M + WIRE_M
