"""The simulated UAV as MAVLink system 1: what its sensors give the companion.

HEARTBEAT (MAV_TYPE_QUADROTOR, generic autopilot), HIL_SENSOR at the IMU rate, ATTITUDE
(its autopilot's AHRS estimate, each GNSS epoch: ``AttitudeReport``; rates from consecutive
reports, :meth:`coopnav_mav.link.encode.Encoder._attitude`), GPS_RAW_INT (its standalone
fix), COOPNAV_GNSS_EPOCH/OBS (raw GNSS), RANGING_BEACON (the UWB range to the UGV, the
beacon's position being the UGV's own fix), SYSTEM_TIME and COOPNAV_TRUTH (marked truth, for
scoring).  It consumes the companion's COOPNAV_NAV_SOLUTION (lockstep handshake); takes
SET_GPS_GLOBAL_ORIGIN as an autopilot's EKF origin and reports it (GPS_GLOBAL_ORIGIN, also
on MAV_CMD_REQUEST_MESSAGE once set); asks TIMESYNC once a second (with the heartbeat) as
ArduPilot does and keeps the companion's answers (:attr:`UavEndpoint.timesync`).  The
companion's ODOMETRY, GPS_INPUT and GLOBAL_POSITION_SENSOR are in its tlog.
"""

from __future__ import annotations

from collections import deque

from coopnav_mav.core.types import (
    AttitudeReport,
    GnssEpoch,
    ImuSample,
    NavSolution,
    StandaloneFix,
    Truth,
    UwbRange,
)
from coopnav_mav.link.convert import unix_us_from_gps
from sitl_sim.endpoints.base import SimEndpoint
from sitl_sim.lockstep import EpochGate


class UavEndpoint(SimEndpoint):
    mav_type = 2  # MAV_TYPE_QUADROTOR
    autopilot = 0  # MAV_AUTOPILOT_GENERIC: the sensors of a HIL vehicle, no flight stack
    params = {"SYSID_THISMAV": 1.0, "INS_HZ": 100.0, "GPS_RATE_HZ": 1.0}

    def __init__(self, link, world, gate: EpochGate | None = None):
        super().__init__(link, world)
        self.params = dict(self.params)
        self.params["INS_HZ"] = float(world.scenario.imu_hz)
        self.params["GPS_RATE_HZ"] = float(world.scenario.gnss_hz)
        self.gate = gate
        self.last_nav: NavSolution | None = None
        self.origin: tuple[int, int, int] | None = None  # lat, lon degE7, alt mm
        self.timesync = {"requests": 0, "answered": 0, "max_rtt_ms": 0.0}
        self._asked: deque[int] = deque(maxlen=16)  # our requests' ts1, newest last

    def send_heartbeat(self) -> None:
        super().send_heartbeat()
        ts1 = self.boot_ns() + 1  # (never 0: that would read as "no time")
        self._asked.append(ts1)
        self.timesync["requests"] += 1
        self.link.send(self.m.MAVLink_timesync_message(0, ts1))

    def requested_message(self, msgid: int):
        if msgid == self.m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN and self.origin is not None:
            return self.send_origin
        return super().requested_message(msgid)

    def send_origin(self) -> None:
        t_us = unix_us_from_gps(self.world.t_gps_s)
        self.link.send(self.m.MAVLink_gps_global_origin_message(*self.origin, t_us))

    def publish(self, events) -> None:
        send = self.link.send
        for e in events:
            tp = type(e)
            if tp is ImuSample:
                send(e)
            elif tp is UwbRange:
                send(e)
            elif getattr(e, "vehicle", getattr(e, "receiver", None)) == "uav" and tp in (
                Truth,
                AttitudeReport,
                GnssEpoch,
                StandaloneFix,
            ):
                send(e)

    def handle(self, item) -> None:
        if isinstance(item, NavSolution):
            self.last_nav = item
            if self.gate is not None:
                self.gate.offer_uav(item)
            return
        get_type = getattr(item, "get_type", None)
        t = get_type() if get_type is not None else ""
        if t == "SET_GPS_GLOBAL_ORIGIN" and self.for_us(item):
            self.origin = (int(item.latitude), int(item.longitude), int(item.altitude))
            self.send_origin()
        elif t == "TIMESYNC" and item.ts1 in self._asked:  # an answer to ours
            self._asked.remove(item.ts1)
            self.timesync["answered"] += 1
            rtt_ms = (self.boot_ns() - item.ts1) * 1e-6
            self.timesync["max_rtt_ms"] = max(self.timesync["max_rtt_ms"], rtt_ms)
