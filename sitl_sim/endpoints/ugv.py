"""The simulated UGV as MAVLink system 2, behaving toward a companion or GCS as an
ArduPilot Rover does.

Sends HEARTBEAT (MAV_TYPE_GROUND_ROVER, MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode MANUAL 0 /
HOLD 4 / GUIDED 15, the armed flag), SYSTEM_TIME, GLOBAL_POSITION_INT, GPS_RAW_INT,
POSITION_TARGET_GLOBAL_INT (the target it drives to), the UGV's raw GNSS and truth, and on
request AUTOPILOT_VERSION, HOME_POSITION and GPS_GLOBAL_ORIGIN; COMMAND_ACK for every command.

Boots as the scenario says (``ugv.initial_mode``/``initial_armed``: HOLD and disarmed, as a
Rover).  Accepts MAV_CMD_DO_SET_MODE and SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM (refused
with STATUSTEXT ``"PreArm: <reason>"`` and MAV_RESULT_FAILED while the scenario's
``ugv.prearm_failure`` is set and the parameter ``ARMING_CHECK`` is not 0, unless forced),
SET_POSITION_TARGET_GLOBAL_INT and SET_POSITION_TARGET_LOCAL_NED (position setpoints, only
when armed and in GUIDED; otherwise ignored with a STATUSTEXT), MAV_CMD_DO_REPOSITION as
COMMAND_INT (switches to GUIDED when its CHANGE_MODE flag is set, as Rover does) and the
lockstep COOPNAV_EPOCH_ACK (HOLD -> ``UgvHold``).  Mode, arming, targets, the navigation
solution and the 1 m-per-epoch motion live in the world's UGV (``sitl_sim.ugv``); every
position it reports (GLOBAL_POSITION_INT, the RANGING_BEACON anchor on the UAV link, the
origin of LOCAL_OFFSET_NED/BODY targets) is its navigation solution, GPS_RAW_INT its raw
fix, as on a real Rover.

The GCS failsafe (:class:`GcsFailsafe`) is ArduPilot Rover's: HEARTBEATs from any other
system keep it quiet; once one has been seen, none for ``FS_GCS_TIMEOUT`` s and then
``FS_TIMEOUT`` s more -> HOLD (``FS_ACTION`` 2; the target is cleared), STATUSTEXT
"GCS Failsafe"; when heartbeats return, "GCS Failsafe Cleared" and the mode stays HOLD
until a GCS commands GUIDED again.  No failsafe while in HOLD.  Liveness is the wall clock
(``time.monotonic``) in both clocks: a link test, which changes the simulated world only
when the failsafe fires.  The parameters are live (PARAM_SET FS_GCS_ENABLE 0 disables it).
"""

from __future__ import annotations

import math
import time
from collections.abc import MutableMapping

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core.enums import UGV_MODE_NAMES, UGV_MODES
from coopnav_mav.core.types import GnssEpoch, StandaloneFix, Truth, UgvGoto, UgvHold, VehicleState
from coopnav_mav.link.convert import alt_ok, e7, ecef_from_e7, lat_lon_e7_ok, unix_us_from_gps
from coopnav_mav.link.messages import EpochAck
from sitl_sim.endpoints.base import SimEndpoint
from sitl_sim.lockstep import EpochGate

FORCE_ARM_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: force
_POS_IGNORE = 0b111  # type_mask bits: x, y, z ignored
_GLOBAL_ABS = (0, 5)  # MAV_FRAME_GLOBAL(_INT): alt AMSL
_GLOBAL_REL = (3, 6)  # relative to home
_GLOBAL_TERRAIN = (10, 11)  # above terrain (flat ground here: relative to home)
FS_ACTION_HOLD = 2.0
SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_INFO = 6


class GcsFailsafe:
    """Rover's GCS failsafe (``Rover::gcs_failsafe_check`` and ``Rover::failsafe_trigger``),
    polled with the time ``now_s`` (seconds, any monotonic clock).

    ``params`` is read at every check: ``FS_GCS_ENABLE`` (0 off), ``FS_GCS_TIMEOUT`` (the
    heartbeat gap that raises the failsafe condition) and ``FS_TIMEOUT`` (how long the
    condition must persist before the action).  Never before a first heartbeat.
    :meth:`check` returns ``"failsafe"`` when the action is due (the mode is not HOLD),
    ``"cleared"`` when heartbeats return after one, else None."""

    def __init__(self, params: MutableMapping[str, float]):
        self.params = params
        self.last_seen_s: float | None = None
        self.lost_since_s: float | None = None
        self.triggered = False
        self.count = 0

    def heartbeat(self, now_s: float) -> None:
        self.last_seen_s = now_s

    def check(self, now_s: float, mode: str) -> str | None:
        p = self.params
        if not p["FS_GCS_ENABLE"] or self.last_seen_s is None:
            return None
        if now_s - self.last_seen_s < p["FS_GCS_TIMEOUT"]:
            self.lost_since_s = None
            if self.triggered:
                self.triggered = False
                return "cleared"
            return None
        if self.lost_since_s is None:
            self.lost_since_s = now_s
        if not self.triggered and now_s - self.lost_since_s > p["FS_TIMEOUT"] and mode != "HOLD":
            self.triggered = True
            self.count += 1
            return "failsafe"
        return None


class UgvEndpoint(SimEndpoint):
    mav_type = 10  # MAV_TYPE_GROUND_ROVER
    autopilot = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    params = {
        "SYSID_THISMAV": 2.0, "FRAME_CLASS": 1.0, "WP_SPEED": 1.0, "FS_ACTION": FS_ACTION_HOLD,
        "FS_GCS_ENABLE": 1.0, "FS_GCS_TIMEOUT": 5.0, "FS_TIMEOUT": 1.5, "ARMING_CHECK": 1.0,
    }  # fmt: skip

    def __init__(self, link, world, gate: EpochGate | None = None):
        super().__init__(link, world)
        self.params = dict(self.params)
        spec = world.scenario.ugv
        self.params["WP_SPEED"] = float(spec.max_step_m * world.scenario.gnss_hz)
        self.params["FS_GCS_ENABLE"] = 1.0 if spec.fs_gcs_enable else 0.0
        self.params["FS_GCS_TIMEOUT"] = float(spec.fs_gcs_timeout_s)
        self.params["FS_TIMEOUT"] = float(spec.fs_timeout_s)
        self.failsafe = GcsFailsafe(self.params)
        self.gate = gate
        ugv = world.ugv
        self.home_ecef_m = world.frame.enu2ecef(np.asarray(ugv.pos_enu_m, dtype=float))
        lat, lon, h = frames.ecef2lla(self.home_ecef_m)
        self.home_lla = (float(lat), float(lon), float(h))
        self.home_frame = frames.LocalFrame(*self.home_lla)
        link.codec.home_h_m = self.home_lla[2]
        self.epoch_seq = -1  # the last GNSS epoch sent (commands answer it)
        self.ignored = 0

    # ------------------------------------------------------------------ state
    @property
    def ugv(self):
        return self.world.ugv

    def base_mode(self) -> int:
        m = self.m
        bm = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        mode = self.ugv.mode
        if mode == "MANUAL":
            bm |= m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            bm |= m.MAV_MODE_FLAG_STABILIZE_ENABLED | m.MAV_MODE_FLAG_GUIDED_ENABLED
            if mode == "GUIDED":
                bm |= m.MAV_MODE_FLAG_AUTO_ENABLED
        if self.ugv.armed:
            bm |= m.MAV_MODE_FLAG_SAFETY_ARMED
        return bm

    def custom_mode(self) -> int:
        return UGV_MODES.get(self.ugv.mode, UGV_MODES["HOLD"])

    def system_status(self) -> int:
        return self.m.MAV_STATE_ACTIVE if self.ugv.armed else self.m.MAV_STATE_STANDBY

    # ------------------------------------------------------------------ failsafe
    def check_failsafe(self) -> None:
        """Poll the GCS failsafe (every tick and before every HEARTBEAT we send)."""
        what = self.failsafe.check(time.monotonic(), self.ugv.mode)
        if what == "failsafe":
            self.world.set_ugv_mode("HOLD", self.ugv.armed)  # FS_ACTION 2; clears the target
            self.statustext("GCS Failsafe", SEVERITY_WARNING)
        elif what == "cleared":
            self.statustext("GCS Failsafe Cleared", SEVERITY_INFO)

    def send_heartbeat(self) -> None:
        self.check_failsafe()
        super().send_heartbeat()

    # ------------------------------------------------------------------ telemetry
    def publish(self, events) -> None:
        self.check_failsafe()
        send = self.link.send
        for e in events:
            tp = type(e)
            if tp is VehicleState or (
                tp in (Truth, GnssEpoch, StandaloneFix)
                and getattr(e, "vehicle", getattr(e, "receiver", None)) == "ugv"
            ):
                if tp is GnssEpoch:
                    self.epoch_seq = max(self.epoch_seq, e.epoch_seq)
                send(e)

    def requested_message(self, msgid: int):
        m = self.m
        if msgid == m.MAVLINK_MSG_ID_HOME_POSITION:
            return self.send_home
        if msgid == m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            return self.send_origin
        return super().requested_message(msgid)

    def _lla_int(self) -> tuple[int, int, int]:
        lat, lon, h = self.home_lla
        return e7(lat), e7(lon), round(h * 1000)

    def send_home(self) -> None:
        la, lo, al = self._lla_int()
        t_us = unix_us_from_gps(self.world.t_gps_s)
        self.link.send(
            self.m.MAVLink_home_position_message(
                la, lo, al, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, t_us
            )
        )

    def send_origin(self) -> None:
        la, lo, al = self._lla_int()
        t_us = unix_us_from_gps(self.world.t_gps_s)
        self.link.send(self.m.MAVLink_gps_global_origin_message(la, lo, al, t_us))

    # ------------------------------------------------------------------ commands
    def handle_command(self, msg, is_int: bool) -> int | None:
        m = self.m
        cmd = msg.command
        if cmd == m.MAV_CMD_DO_SET_MODE:
            return self._set_mode(int(msg.param1), int(msg.param2))
        if cmd == m.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(msg)
        if cmd == m.MAV_CMD_DO_REPOSITION:
            return self._reposition(msg) if is_int else None  # Rover: COMMAND_INT only
        return None

    def _arm(self, msg) -> int:
        """Arm or disarm; arming is refused while the scenario's pre-arm failure stands
        (Rover: STATUSTEXT "PreArm: ..." and MAV_RESULT_FAILED), unless forced."""
        m = self.m
        if not math.isfinite(msg.param1):
            self.stats["cmd_invalid"] += 1
            return m.MAV_RESULT_DENIED
        arm = msg.param1 > 0.5
        reason = self.world.scenario.ugv.prearm_failure
        forced = math.isfinite(msg.param2) and round(msg.param2) == FORCE_ARM_MAGIC
        if arm and not self.ugv.armed and reason and self.params["ARMING_CHECK"] and not forced:
            self.statustext(f"PreArm: {reason}", SEVERITY_CRITICAL)
            return m.MAV_RESULT_FAILED
        self.world.set_ugv_mode(self.ugv.mode, arm)
        return m.MAV_RESULT_ACCEPTED

    def _set_mode(self, base_mode: int, custom: int) -> int:
        m = self.m
        if not base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or custom not in UGV_MODE_NAMES:
            self.statustext(f"Mode change to {custom} failed: unsupported")
            return m.MAV_RESULT_FAILED
        self.world.set_ugv_mode(UGV_MODE_NAMES[custom], self.ugv.armed)
        return m.MAV_RESULT_ACCEPTED

    def _reposition(self, msg) -> int:
        m = self.m
        change_mode = (
            int(msg.param2) & m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
            if math.isfinite(msg.param2)
            else 0
        )
        if self.ugv.mode != "GUIDED" and not change_mode:
            return m.MAV_RESULT_DENIED
        tgt = self._global_target(msg.frame, msg.x, msg.y, msg.z, nan_alt_ok=True)
        if tgt is None:
            return m.MAV_RESULT_DENIED
        if not self.ugv.armed:
            self.statustext("Reposition denied: not armed")
            return m.MAV_RESULT_DENIED
        if self.ugv.mode != "GUIDED":
            self.world.set_ugv_mode("GUIDED", True)
        self._goto(tgt)
        return m.MAV_RESULT_ACCEPTED

    def _global_target(self, frame: int, lat_e7: int, lon_e7: int, alt: float, nan_alt_ok=False):
        """ECEF of a global setpoint, or None (counted) if it is unusable.  A rover ignores
        the altitude; it is only used to convert.  NaN is 'current altitude' for
        DO_REPOSITION (``nan_alt_ok``) and invalid in a position target."""
        if not lat_lon_e7_ok(lat_e7, lon_e7) or (lat_e7 == 0 and lon_e7 == 0):
            self.stats["cmd_out_of_range"] += 1
            return None
        if math.isinf(alt) or (math.isnan(alt) and not nan_alt_ok):
            self.stats["cmd_invalid"] += 1
            return None
        h0 = self.home_lla[2]
        if math.isnan(alt):
            h = h0
        elif frame in _GLOBAL_ABS:
            h = alt
        elif frame in _GLOBAL_REL or frame in _GLOBAL_TERRAIN:
            h = h0 + alt
        else:
            self.stats["cmd_bad_frame"] += 1
            return None
        if not alt_ok(h):
            self.stats["cmd_out_of_range"] += 1
            return None
        return ecef_from_e7(lat_e7, lon_e7, h)

    def _local_target(self, msg):
        x, y, z = msg.x, msg.y, msg.z
        if not all(math.isfinite(v) for v in (x, y, z)) or max(abs(x), abs(y)) > 1e5:
            self.stats["cmd_invalid"] += 1
            return None
        f = msg.coordinate_frame
        m = self.m
        if f == m.MAV_FRAME_LOCAL_NED:
            return self.home_frame.enu2ecef([y, x, -z])
        pos = self.ugv.nav_pos_ecef_m  # offsets are from where the UGV thinks it is
        if pos is None:
            self.stats["cmd_no_position"] += 1
            return None
        here = frames.LocalFrame.at_ecef(pos)
        if f == m.MAV_FRAME_LOCAL_OFFSET_NED:
            return here.enu2ecef([y, x, -z])
        if f in (m.MAV_FRAME_BODY_NED, m.MAV_FRAME_BODY_OFFSET_NED, m.MAV_FRAME_BODY_FRD):
            hd = float(getattr(self.ugv, "heading_rad", 0.0))
            n = x * math.cos(hd) - y * math.sin(hd)
            e = x * math.sin(hd) + y * math.cos(hd)
            return here.enu2ecef([e, n, -z])
        self.stats["cmd_bad_frame"] += 1
        return None

    def _guided_ok(self, what: str) -> bool:
        """ArduPilot ignores guided setpoints unless armed and in GUIDED."""
        if self.ugv.mode != "GUIDED":
            self.ignored += 1
            self.statustext(f"{what} ignored: not in GUIDED mode")
            return False
        if not self.ugv.armed:
            self.ignored += 1
            self.statustext(f"{what} ignored: not armed")
            return False
        return True

    def _goto(self, tgt_ecef: np.ndarray) -> None:
        self.world.command(UgvGoto(self.world.t_gps_s, tgt_ecef, self.epoch_seq))

    def handle(self, item) -> None:
        if isinstance(item, EpochAck):
            if item.target_system in (0, self.sysid):
                if item.action == "hold":
                    self.world.command(UgvHold(self.world.t_gps_s, item.epoch_seq))
                if self.gate is not None:
                    self.gate.offer_ugv(item)
            return
        get_type = getattr(item, "get_type", None)
        if get_type is None or not self.for_us(item):
            return
        t = get_type()
        m = self.m
        if t == "HEARTBEAT":
            if item.get_srcSystem() != self.sysid:  # a GCS or companion is there
                self.failsafe.heartbeat(time.monotonic())
        elif t == "SET_MODE":
            result = self._set_mode(int(item.base_mode), int(item.custom_mode))
            self.ack(item, m.MAVLINK_MSG_ID_SET_MODE, result)  # as ArduPilot acks SET_MODE
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            if item.type_mask & _POS_IGNORE == _POS_IGNORE:
                self.stats["cmd_unsupported"] += 1
                self.statustext("Velocity/attitude setpoints are not supported")
                return
            if not self._guided_ok("Position target"):
                return
            tgt = self._global_target(item.coordinate_frame, item.lat_int, item.lon_int, item.alt)
            if tgt is not None:
                self._goto(tgt)
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            if item.type_mask & _POS_IGNORE == _POS_IGNORE:
                self.stats["cmd_unsupported"] += 1
                self.statustext("Velocity/attitude setpoints are not supported")
                return
            if not self._guided_ok("Position target"):
                return
            tgt = self._local_target(item)
            if tgt is not None:
                self._goto(tgt)
