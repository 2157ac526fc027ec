"""MAVSDK 4 (the native binding: ``mavsdk.Mavsdk``, plugins under ``mavsdk.plugins``)
discovers, arms and drives the simulated UGV as it would an ArduPilot Rover."""

from __future__ import annotations

import json
import math
import subprocess
import time

import pytest

mavsdk = pytest.importorskip("mavsdk")

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Offboard, PositionGlobalYaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

from coopnav_mav.core.types import UgvGoto  # noqa: E402
from coopnav_mav.link.ugv import MavsdkUgvClient  # noqa: E402

from testkit import free_udp_port, sim_child  # noqa: E402

M_PER_DEG = 111_320.0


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
    """coopnav-sim sending its UGV to a MAVSDK listening port (udpout -> udpin://)."""
    port = free_udp_port()
    stats = tmp_path / "stats.json"
    with sim_child(
        "--uav", f"udpout:127.0.0.1:{free_udp_port()}", "--ugv", f"udpout:127.0.0.1:{port}",
        "--scenario", "open-sky", "--seed", "6", "--duration", "300", "--speed", "4",
        "--stats", str(stats), "--quiet", stderr=subprocess.PIPE,
    ) as proc:  # fmt: skip
        yield port, proc, stats


def test_mavsdk_discovers_arms_and_drives_the_sim_ugv(sim_ugv):
    port, proc, stats = sim_ugv
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    with Mavsdk(cfg) as sdk:
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(15.0)
        assert system is not None, "MAVSDK did not discover the UGV"
        tel, act = Telemetry(system), Action(system)
        assert _until(lambda: _has_position(tel), 10)
        assert _until(tel.armed, 5)  # the scenario starts armed in GUIDED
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
