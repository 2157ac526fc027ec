"""What every simulated MAVLink system does toward a GCS or companion: HEARTBEAT and
SYSTEM_TIME, COMMAND_ACK for every command addressed to it, and graceful answers to the
requests MAVSDK and MAVProxy make on connecting (AUTOPILOT_VERSION, parameters, an empty
mission, message intervals, TIMESYNC), as an ArduPilot vehicle answers them.

Subclasses add their vehicle's telemetry and commands (``handle_command``/``handle``).
"""

from __future__ import annotations

import time
from typing import Any

from coopnav_mav.link.convert import unix_us_from_gps
from coopnav_mav.link.transports import Link

RATE_LIMIT_STATUSTEXT_S = 1.0  # per distinct text (MAVSDK's offboard streams at 20 Hz)


class SimEndpoint:
    """One simulated MAVLink system on one link."""

    mav_type = 0
    autopilot = 8  # MAV_AUTOPILOT_INVALID
    params: dict[str, float] = {}

    def __init__(self, link: Link, world: Any):
        self.link = link
        self.world = world
        self.m = link.codec.m
        self.boot_t_gps_s = float(world.t_gps_s)
        link.codec.boot_t_gps_s = self.boot_t_gps_s
        self.stats = link.counters
        self._text_last: dict[str, float] = {}
        self._param_names = list(self.params)

    @property
    def sysid(self) -> int:
        return self.link.sysid

    # ------------------------------------------------------------------ periodic
    def base_mode(self) -> int:
        return 0

    def custom_mode(self) -> int:
        return 0

    def system_status(self) -> int:
        return self.m.MAV_STATE_ACTIVE

    def send_heartbeat(self) -> None:
        m = self.m
        self.link.send(
            m.MAVLink_heartbeat_message(
                self.mav_type, self.autopilot, self.base_mode(), self.custom_mode(),
                self.system_status(), 3,
            )
        )  # fmt: skip

    def send_system_time(self, t_gps_s: float) -> None:
        self.link.send(
            self.m.MAVLink_system_time_message(
                unix_us_from_gps(t_gps_s), self.link.codec.boot_ms(t_gps_s)
            )
        )

    def boot_ns(self) -> int:
        """Our clock (TIMESYNC's): nanoseconds of simulated time since boot."""
        return max(0, round((float(self.world.t_gps_s) - self.boot_t_gps_s) * 1e9))

    def statustext(self, text: str, severity: int = 4) -> None:
        """STATUSTEXT (severity WARNING by default), at most once a second per text."""
        now = time.monotonic()
        if now - self._text_last.get(text, -1e9) < RATE_LIMIT_STATUSTEXT_S:
            return
        self._text_last[text] = now
        self.link.send(self.m.MAVLink_statustext_message(severity, text.encode()[:50]))

    def ack(self, msg, command: int, result: int) -> None:
        self.link.send(
            self.m.MAVLink_command_ack_message(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    # ------------------------------------------------------------------ receiving
    def service(self) -> list:
        """Read and handle everything pending; returns the decoded items."""
        items = self.link.recv()
        for it in items:
            self.dispatch(it)
        return items

    def for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        return ts in (0, self.sysid)

    def dispatch(self, item) -> None:
        get_type = getattr(item, "get_type", None)
        if get_type is None:
            self.handle(item)
            return
        t = get_type()
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            if self.for_us(item):
                self._command(item, t == "COMMAND_INT")
            return
        if t == "PARAM_REQUEST_LIST" and self.for_us(item):
            for i in range(len(self._param_names)):
                self._send_param(i)
        elif t == "PARAM_REQUEST_READ" and self.for_us(item):
            name = item.param_id if isinstance(item.param_id, str) else item.param_id.decode()
            idx = item.param_index if item.param_index >= 0 else self._index(name)
            if 0 <= idx < len(self._param_names):
                self._send_param(idx)
        elif t == "PARAM_SET" and self.for_us(item):
            name = item.param_id if isinstance(item.param_id, str) else item.param_id.decode()
            idx = self._index(name)
            if idx >= 0:
                self.params[name] = float(item.param_value)
                self._send_param(idx)
        elif t == "MISSION_REQUEST_LIST" and self.for_us(item):
            self.link.send(
                self.m.MAVLink_mission_count_message(
                    item.get_srcSystem(), item.get_srcComponent(), 0, item.mission_type
                )
            )
        elif t == "TIMESYNC" and item.tc1 == 0:  # answered in our boot clock, as ArduPilot
            self.link.send(self.m.MAVLink_timesync_message(self.boot_ns(), item.ts1))
        else:
            self.handle(item)

    def _index(self, name: str) -> int:
        return self._param_names.index(name) if name in self._param_names else -1

    def _send_param(self, i: int) -> None:
        name = self._param_names[i]
        self.link.send(
            self.m.MAVLink_param_value_message(
                name.encode(), float(self.params[name]), self.m.MAV_PARAM_TYPE_REAL32,
                len(self._param_names), i,
            )
        )  # fmt: skip

    def _command(self, msg, is_int: bool) -> None:
        m = self.m
        cmd = msg.command
        if cmd == m.MAV_CMD_REQUEST_MESSAGE:
            sender = self.requested_message(int(msg.param1))
            self.ack(msg, cmd, m.MAV_RESULT_ACCEPTED if sender else m.MAV_RESULT_UNSUPPORTED)
            if sender:
                sender()
            return
        if cmd == m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(msg, cmd, m.MAV_RESULT_ACCEPTED)
            self.send_autopilot_version()
            return
        if cmd == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.ack(msg, cmd, m.MAV_RESULT_ACCEPTED)  # our rates are fixed; accept as AP does
            return
        result = self.handle_command(msg, is_int)
        self.ack(msg, cmd, m.MAV_RESULT_UNSUPPORTED if result is None else result)

    # ------------------------------------------------------------------ for subclasses
    def handle_command(self, msg, is_int: bool) -> int | None:
        """Handle a COMMAND_LONG/INT addressed to us; return a MAV_RESULT (None:
        unsupported)."""
        return None

    def handle(self, item) -> None:
        """Anything else received (decoded dataclasses or pymavlink messages)."""

    def requested_message(self, msgid: int):
        if msgid == self.m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.send_autopilot_version
        if msgid == self.m.MAVLINK_MSG_ID_HEARTBEAT:
            return self.send_heartbeat
        return None

    def send_autopilot_version(self) -> None:
        m = self.m
        caps = (
            m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        )
        version = (4 << 24) | (5 << 16) | (0 << 8) | 255  # "4.5.0 official", as Rover reports
        self.link.send(
            m.MAVLink_autopilot_version_message(
                caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5740,
                self.sysid, [0] * 18,
            )
        )  # fmt: skip
