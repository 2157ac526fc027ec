"""The simulated UAV as MAVLink system 1: what its sensors give the companion.

HEARTBEAT (MAV_TYPE_QUADROTOR, generic autopilot), HIL_SENSOR at the IMU rate, ATTITUDE
(its autopilot's AHRS estimate, each GNSS epoch: ``AttitudeReport``; rates from consecutive
reports, :meth:`coopnav_mav.link.encode.Encoder._attitude`), GPS_RAW_INT (its standalone
fix), COOPNAV_GNSS_EPOCH/OBS (raw GNSS), RANGING_BEACON (the UWB range to the UGV, the
beacon's position being the UGV's own fix), SYSTEM_TIME and COOPNAV_TRUTH (marked truth, for
scoring).  It consumes the companion's COOPNAV_NAV_SOLUTION (lockstep handshake).  Asked for
its mission (MISSION_REQUEST_LIST), it gives the waypoints it flies
(:meth:`sitl_sim.scenario.Scenario.mission`, :func:`coopnav_mav.link.mission.mission_items`).
"""

from __future__ import annotations

from coopnav_mav.core.types import (
    AttitudeReport,
    GnssEpoch,
    ImuSample,
    NavSolution,
    StandaloneFix,
    Truth,
    UwbRange,
)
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
        self._mission: list | None = None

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

    def mission_items(self, request) -> list:
        if self._mission is None:
            from coopnav_mav.link.mission import mission_items

            mission = self.world.scenario.mission(self.boot_t_gps_s)
            self._mission = mission_items(self.m, mission, 0, 0)
        src = (request.get_srcSystem(), request.get_srcComponent())
        for it in self._mission:
            it.target_system, it.target_component = src
        return self._mission

    def handle(self, item) -> None:
        if isinstance(item, NavSolution):
            self.last_nav = item
            if self.gate is not None:
                self.gate.offer_uav(item)
