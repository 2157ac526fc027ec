"""The UGV supervisor against a scripted Rover over real UDP: GUIDED and arming commanded
until acknowledged (retried without an ack, backed off after a refusal), the waypoint
held back until the UGV is ready, checked against the UGV's POSITION_TARGET_GLOBAL_INT,
and sent again when the UGV comes back to GUIDED after leaving it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from coopnav_mav.app import ugvctl
from coopnav_mav.app.ugvctl import UgvSupervisor
from coopnav_mav.core.enums import UGV_MODES
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.types import UgvGoto
from coopnav_mav.link.convert import ecef_from_e7
from coopnav_mav.link.transports import Link

from testkit import free_udp_port

pytestmark = pytest.mark.integration

HERE = LocalFrame(0.7, -1.4, 300.0)


class Rover:
    """A scripted ArduPilot Rover: HEARTBEAT with its mode, COMMAND_ACK by a script."""

    def __init__(self, port: int):
        self.link = Link(f"udpin:127.0.0.1:{port}", sysid=2, compid=1)
        self.m = self.link.codec.m
        self.mode, self.armed = "HOLD", False
        self.script: dict[int, list[int | None]] = {}  # command -> results (None: no ack)
        self.commands: list[tuple[int, int]] = []  # (command, confirmation)
        self.targets: list[np.ndarray] = []

    def heartbeat(self) -> None:
        m = self.m
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED * self.armed)
        self.link.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GROUND_ROVER,
                       m.MAV_AUTOPILOT_ARDUPILOTMEGA, base, UGV_MODES[self.mode], 4, 3))  # fmt: skip

    def serve(self) -> None:
        m = self.m
        for msg in self.link.recv():
            t = msg.get_type() if hasattr(msg, "get_type") else ""
            if t == "COMMAND_LONG":
                self.commands.append((msg.command, msg.confirmation))
                results = self.script.get(msg.command, [])
                result = results.pop(0) if results else m.MAV_RESULT_ACCEPTED
                if result is None:
                    continue  # lost
                if result == m.MAV_RESULT_ACCEPTED:
                    if msg.command == m.MAV_CMD_DO_SET_MODE:
                        self.mode = {v: k for k, v in UGV_MODES.items()}[int(msg.param2)]
                    elif msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
                        self.armed = msg.param1 > 0.5
                self.link.send(m.MAVLink_command_ack_message(msg.command, result, 0, 0, 250, 191))
                self.heartbeat()
            elif t == "SET_POSITION_TARGET_GLOBAL_INT":
                tgt = ecef_from_e7(msg.lat_int, msg.lon_int, msg.alt)
                self.targets.append(tgt)
                self.link.send(m.MAVLink_position_target_global_int_message(
                    0, 6, 0xFF8, msg.lat_int, msg.lon_int, msg.alt, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip


def _pump(sup: UgvSupervisor, rover: Rover, seconds: float, until=None) -> bool:
    end = time.monotonic() + seconds
    next_hb = 0.0
    while time.monotonic() < end:
        now = time.monotonic()
        if now >= next_hb:
            rover.heartbeat()
            sup.send_heartbeat()
            next_hb = now + 0.2
        rover.serve()
        lk = sup.link
        for fr in lk.recv_frames():
            for it in lk.codec.decode(fr):
                if hasattr(it, "get_type"):
                    sup.on_message(it, time.monotonic())
            if fr.msgid == lk.codec.layouts.POSITION_TARGET_GLOBAL_INT.msgid:
                sup.on_target_report(lk.codec.session.target(fr.sysid))
        sup.tick(time.monotonic())
        if until is not None and until():
            return True
        time.sleep(0.005)
    return until is None


def test_guided_and_arming_are_kept_and_the_waypoint_follows(monkeypatch):
    monkeypatch.setattr(ugvctl, "COMMAND_TIMEOUT_S", 0.2)
    monkeypatch.setattr(ugvctl, "BACKOFF_S", 0.3)
    port = free_udp_port()
    rover = Rover(port)
    m = rover.m
    rover.script = {
        m.MAV_CMD_DO_SET_MODE: [None],  # the first one is lost: retried
        m.MAV_CMD_COMPONENT_ARM_DISARM: [m.MAV_RESULT_DENIED],  # refused once: backed off
    }
    sup = UgvSupervisor(Link(f"udpout:127.0.0.1:{port}", sysid=250, compid=191))
    try:
        goto = UgvGoto(100.0, HERE.enu2ecef([5.0, 3.0, 0.0]), 7)
        assert _pump(sup, rover, 3.0, until=lambda: sup.mode == "HOLD")
        assert not sup.command(goto, lockstep=False)  # not ready: kept for later
        assert sup.counters["waypoints_deferred"] == 1
        assert _pump(sup, rover, 5.0, until=lambda: sup.mode == "GUIDED" and sup.armed)
        assert _pump(sup, rover, 2.0, until=lambda: sup.counters["target_confirmed"] == 1)
        set_mode = [c for c in rover.commands if c[0] == m.MAV_CMD_DO_SET_MODE]
        assert [c[1] for c in set_mode] == [0, 1]  # the retry counts its confirmation up
        arms = [c for c in rover.commands if c[0] == m.MAV_CMD_COMPONENT_ARM_DISARM]
        assert len(arms) == 2 and sup.counters["nacks"] == 1 and sup.acks == 2
        np.testing.assert_allclose(rover.targets[0], goto.target_pos_ecef_m, rtol=0, atol=0.02)

        rover.mode = "HOLD"  # e.g. its GCS failsafe: Rover clears the target and holds
        assert _pump(sup, rover, 5.0, until=lambda: sup.counters["mode_restored"] == 1)
        assert _pump(sup, rover, 2.0, until=lambda: len(rover.targets) == 2)
        assert sup.counters["target_resent"] == 1 and rover.mode == "GUIDED"
        np.testing.assert_allclose(rover.targets[1], goto.target_pos_ecef_m, rtol=0, atol=0.02)
    finally:
        sup.close()
        sup.link.close()
        rover.link.close()


def test_strategy_none_leaves_the_ugv_alone():
    port = free_udp_port()
    rover = Rover(port)
    sup = UgvSupervisor(Link(f"udpout:127.0.0.1:{port}", sysid=250, compid=191),
                        keep_guided=False)  # fmt: skip
    try:
        assert _pump(sup, rover, 1.0, until=lambda: sup.mode == "HOLD")
        _pump(sup, rover, 0.5)
        assert rover.commands == [] and sup.counters["mode_commands"] == 0
    finally:
        sup.link.close()
        rover.link.close()
