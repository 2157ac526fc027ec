"""The UGV supervisor against a scripted Rover over real UDP.

* with ``arm``: GUIDED and arming requested once each (an acknowledged command is not sent
  again while the Rover's 1 Hz heartbeat catches up: no flood), retried at most once every
  ``retry_s`` without an answer, backed off after a refusal, given up with the Rover's
  reason after ``give_up_after`` failures;
* without: nothing is commanded; the waypoint waits until the operator has put the UGV
  in GUIDED and armed it, and is sent again when the UGV comes back to GUIDED after
  leaving it;
* every waypoint is checked against the UGV's POSITION_TARGET_GLOBAL_INT.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from coopnav_mav.app.ugvctl import RetryPolicy, UgvSupervisor
from coopnav_mav.core.enums import UGV_MODES
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.types import UgvGoto
from coopnav_mav.link.convert import ecef_from_e7
from coopnav_mav.link.transports import Link

from testkit import free_udp_port

pytestmark = pytest.mark.integration

HERE = LocalFrame(0.7, -1.4, 300.0)
FAST = RetryPolicy(retry_s=0.15, sends=2, backoff_s=0.3, backoff_max_s=2.0, give_up_after=3)


class Rover:
    """A scripted ArduPilot Rover: HEARTBEAT with its mode every ``hb_period_s`` (Rover's
    1 Hz), COMMAND_ACK by a script (default: accept), STATUSTEXT before a refusal."""

    def __init__(self, port: int, mode: str = "HOLD", hb_period_s: float = 1.0):
        self.link = Link(f"udpin:127.0.0.1:{port}", sysid=2, compid=1)
        self.m = self.link.codec.m
        self.mode, self.armed = mode, False
        self.hb_period_s = hb_period_s
        self.next_hb = 0.0
        self.script: dict[int, list[int | None]] = {}  # command -> results (None: no ack)
        self.refusal_text = "PreArm: Hardware safety switch"
        self.commands: list[tuple[int, int, float]] = []  # (command, confirmation, time)
        self.targets: list[np.ndarray] = []

    def heartbeat(self) -> None:
        m = self.m
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED * self.armed)
        self.link.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GROUND_ROVER,
                       m.MAV_AUTOPILOT_ARDUPILOTMEGA, base, UGV_MODES[self.mode], 4, 3))  # fmt: skip

    def serve(self) -> None:
        m = self.m
        now = time.monotonic()
        if now >= self.next_hb:
            self.heartbeat()
            self.next_hb = now + self.hb_period_s
        for msg in self.link.recv():
            t = msg.get_type() if hasattr(msg, "get_type") else ""
            if t == "COMMAND_LONG":
                self.commands.append((msg.command, msg.confirmation, now))
                results = self.script.get(msg.command, [])
                result = results.pop(0) if results else m.MAV_RESULT_ACCEPTED
                if result is None:
                    continue  # lost
                if result == m.MAV_RESULT_ACCEPTED:
                    if msg.command == m.MAV_CMD_DO_SET_MODE:
                        self.mode = {v: k for k, v in UGV_MODES.items()}[int(msg.param2)]
                    elif msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
                        self.armed = msg.param1 > 0.5
                else:
                    self.link.send(m.MAVLink_statustext_message(2, self.refusal_text.encode()))
                self.link.send(m.MAVLink_command_ack_message(msg.command, result, 0, 0, 250, 191))
            elif t == "SET_POSITION_TARGET_GLOBAL_INT":
                tgt = ecef_from_e7(msg.lat_int, msg.lon_int, msg.alt)
                self.targets.append(tgt)
                self.link.send(m.MAVLink_position_target_global_int_message(
                    0, 6, 0xFF8, msg.lat_int, msg.lon_int, msg.alt, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip

    def sent(self, command: int) -> list[tuple[int, int, float]]:
        return [c for c in self.commands if c[0] == command]


def _pump(sup: UgvSupervisor, rover: Rover, seconds: float, until=None) -> bool:
    end = time.monotonic() + seconds
    next_hb = 0.0
    while time.monotonic() < end:
        now = time.monotonic()
        if now >= next_hb:
            sup.send_heartbeat()
            next_hb = now + 0.5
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
        time.sleep(0.002)
    return until is None


@pytest.fixture
def pair():
    """``make(**supervisor_kw, mode=..., hb_period_s=...) -> (supervisor, rover)``."""
    made = []

    def make(mode="HOLD", hb_period_s=1.0, **kw):
        port = free_udp_port()
        rover = Rover(port, mode, hb_period_s)
        sup = UgvSupervisor(Link(f"udpout:127.0.0.1:{port}", sysid=250, compid=191), **kw)
        made.append((sup, rover))
        return sup, rover

    yield make
    for sup, rover in made:
        sup.close()
        sup.link.close()
        rover.link.close()


def test_an_acknowledged_command_goes_once_while_the_heartbeat_catches_up(pair):
    """The flood: each command acknowledged at once, the heartbeat only once a second (a
    real Rover's rate).  One DO_SET_MODE and one arming command in 2 s, not one a loop."""
    sup, rover = pair(arm=True)
    m = rover.m
    assert _pump(sup, rover, 3.0, until=lambda: sup.mode == "HOLD")
    _pump(sup, rover, 2.0)
    assert len(rover.sent(m.MAV_CMD_DO_SET_MODE)) == 1
    assert len(rover.sent(m.MAV_CMD_COMPONENT_ARM_DISARM)) == 1
    assert rover.mode == "GUIDED" and rover.armed and sup.ready
    assert sup.acks == 2 and sup.commands_sent == {"GUIDED": 1, "arm": 1}
    # the ack is believed before the heartbeat: arming followed the mode's ack at once
    keys = (m.MAV_CMD_DO_SET_MODE, m.MAV_CMD_COMPONENT_ARM_DISARM)
    (mode_t,), (arm_t,) = ([c[2] for c in rover.sent(k)] for k in keys)
    assert arm_t - mode_t < 0.5


@pytest.mark.parametrize("boot", ["HOLD", "MANUAL"])
def test_guided_and_arming_requested_retried_and_the_waypoint_follows(pair, boot):
    sup, rover = pair(mode=boot, hb_period_s=0.2, arm=True, policy=FAST)
    m = rover.m
    rover.script = {
        m.MAV_CMD_DO_SET_MODE: [None],  # the first one is lost: retried
        m.MAV_CMD_COMPONENT_ARM_DISARM: [m.MAV_RESULT_FAILED],  # refused once: backed off
    }
    goto = UgvGoto(100.0, HERE.enu2ecef([5.0, 3.0, 0.0]), 7)
    assert _pump(sup, rover, 3.0, until=lambda: sup.mode == boot)
    assert not sup.command(goto, lockstep=False)  # not ready: kept for later
    assert sup.counters["waypoints_deferred"] == 1 and rover.targets == []
    assert _pump(sup, rover, 5.0, until=lambda: sup.ready)
    assert _pump(sup, rover, 2.0, until=lambda: sup.counters["target_confirmed"] == 1)
    set_mode = rover.sent(m.MAV_CMD_DO_SET_MODE)
    assert [c[1] for c in set_mode] == [0, 1]  # the retry counts its confirmation up
    assert set_mode[1][2] - set_mode[0][2] >= FAST.retry_s - 0.01  # not sooner
    arms = rover.sent(m.MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(arms) == 2 and sup.counters["nacks"] == 1 and sup.acks == 2
    assert arms[1][2] - arms[0][2] >= FAST.backoff_s - 0.01  # backed off after the refusal
    assert any("Hardware safety switch" in t for t in sup.texts)
    np.testing.assert_allclose(rover.targets[0], goto.target_pos_ecef_m, rtol=0, atol=0.02)

    rover.mode = "HOLD"  # e.g. its GCS failsafe: Rover clears the target and holds
    assert _pump(sup, rover, 5.0, until=lambda: sup.counters["mode_restored"] == 1)
    assert _pump(sup, rover, 2.0, until=lambda: len(rover.targets) == 2)
    assert sup.counters["target_resent"] == 1 and rover.mode == "GUIDED"
    np.testing.assert_allclose(rover.targets[1], goto.target_pos_ecef_m, rtol=0, atol=0.02)


def test_a_refused_arming_backs_off_and_is_given_up_with_the_reason(pair):
    sup, rover = pair(mode="GUIDED", hb_period_s=0.2, arm=True, policy=FAST)
    m = rover.m
    rover.script = {m.MAV_CMD_COMPONENT_ARM_DISARM: [m.MAV_RESULT_FAILED] * 99}
    assert _pump(sup, rover, 3.0, until=lambda: sup.mode == "GUIDED")
    assert _pump(sup, rover, 5.0, until=lambda: sup.counters["gave_up"] == 1)
    _pump(sup, rover, 1.5)  # nothing more after giving up
    arms = rover.sent(m.MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(arms) == FAST.give_up_after
    gaps = np.diff([c[2] for c in arms])
    np.testing.assert_allclose(gaps, [0.3, 0.6], rtol=0, atol=0.1)  # 0.3 s doubling
    (notice,) = sup.notices
    assert "arm the UGV" in notice and "PreArm: Hardware safety switch" in notice
    assert "waiting for GUIDED + armed" in sup.wait_reason()
    assert sup.lockstep_ack_ready(time.monotonic())  # nothing in flight, nothing due
    rover.armed = True  # the operator armed it by hand: the supervisor goes on
    assert _pump(sup, rover, 2.0, until=lambda: sup.ready)
    assert sup.wait_reason() is None


def test_a_command_never_acknowledged_is_retried_once_a_retry_interval_then_given_up(pair):
    sup, rover = pair(hb_period_s=0.2, arm=True, policy=FAST)
    m = rover.m
    rover.script = {m.MAV_CMD_DO_SET_MODE: [None] * 99}
    assert _pump(sup, rover, 6.0, until=lambda: sup.counters["gave_up"] == 1)
    sends = rover.sent(m.MAV_CMD_DO_SET_MODE)
    assert len(sends) == FAST.sends * FAST.give_up_after
    assert [c[1] for c in sends] == [0, 1] * FAST.give_up_after
    assert min(np.diff([c[2] for c in sends])) >= FAST.retry_s - 0.01
    assert "no COMMAND_ACK" in sup.notices[-1] and sup.counters["command_timeouts"] == 3


def test_without_arm_it_waits_for_the_operator_and_commands_nothing(pair):
    sup, rover = pair(hb_period_s=0.2)
    goto = UgvGoto(100.0, HERE.enu2ecef([5.0, 3.0, 0.0]), 7)
    assert _pump(sup, rover, 3.0, until=lambda: sup.mode == "HOLD")
    assert not sup.command(goto, lockstep=False)
    _pump(sup, rover, 1.0)
    assert rover.commands == [] and rover.targets == []
    assert sup.wait_reason() == "UGV in HOLD, disarmed: waiting for GUIDED + armed"
    rover.mode, rover.armed = "GUIDED", True  # the operator
    assert _pump(sup, rover, 2.0, until=lambda: sup.counters["target_confirmed"] == 1)
    assert rover.commands == [] and len(rover.targets) == 1
    assert sup.deferred_sent == 1 and sup.wait_reason() is None
    rover.mode = "HOLD"  # the operator takes it back: no more waypoints, nothing commanded
    assert _pump(sup, rover, 2.0, until=lambda: not sup.ready)
    assert not sup.command(UgvGoto(101.0, HERE.enu2ecef([6.0, 3.0, 0.0]), 8), lockstep=False)
    _pump(sup, rover, 0.6)
    assert rover.commands == [] and len(rover.targets) == 1
    rover.mode = "GUIDED"  # and gives it back: the newest waypoint goes
    assert _pump(sup, rover, 2.0, until=lambda: len(rover.targets) == 2)
    np.testing.assert_allclose(rover.targets[1], HERE.enu2ecef([6.0, 3.0, 0.0]), rtol=0, atol=0.02)


def test_a_parked_ugv_is_left_alone(pair):
    sup, rover = pair(keep_guided=False, arm=True)
    assert _pump(sup, rover, 3.0, until=lambda: sup.mode == "HOLD")
    rover.mode, rover.armed = "GUIDED", True
    _pump(sup, rover, 1.5)
    assert not sup.command(UgvGoto(100.0, HERE.enu2ecef([5.0, 3.0, 0.0]), 7), lockstep=False)
    _pump(sup, rover, 0.5)
    assert rover.commands == [] and rover.targets == [] and sup.counters["mode_commands"] == 0
    assert sup.wait_reason() is None
