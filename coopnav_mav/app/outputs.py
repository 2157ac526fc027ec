"""``coopnav run --output``: the fused solution for the UAV's autopilot, at a set rate.

Which messages (:data:`~coopnav_mav.core.enums.OUTPUTS`; their fields and datums:
:mod:`coopnav_mav.link.navmsgs`): ``odometry`` (ArduPilot's preferred external navigation
input, PX4's external vision), ``gps-input`` (ArduPilot's MAVLink GPS), ``global-position-sensor``
(PX4's auxiliary global position), any of them together, or ``none``.

When: at ``(n + 1/2) / rate`` s of GPS time (10 Hz by default), as soon as the UAV's data
(its IMU samples) have reached that instant.  Each carries the last epoch's usable
solution extrapolated to it (:class:`~coopnav_mav.core.fused.FusedState`: constant
velocity, the covariance propagated); the half period keeps every instant off the GNSS
epochs (whole seconds), so each uses the newest epoch's solution.  Gaps are not filled
in: after one, the newest instant only.  Nothing goes out before the first usable
solution, while the solution is not usable or older than :data:`MAX_AGE_S`, or while the
UAV link is lost (:meth:`NavOutputs.stop`); ODOMETRY's ``reset_counter`` counts the
restarts (and a change of origin).  All of it on the data's time: a replay of the same
data sends the same messages.

Time: GPS_INPUT carries UNIX and GPS time; ODOMETRY's and GLOBAL_POSITION_SENSOR's
``time_usec`` is the instant in the autopilot's boot clock, from its SYSTEM_TIME (UNIX
microseconds before it has sent one).  TIMESYNC (:class:`~coopnav_mav.link.timesync.TimeSync`)
is answered and requested once a second; its mapping of our clock to the autopilot's
gives GLOBAL_POSITION_SENSOR's ``processing_time``, the output's age when sent.

Origin (ODOMETRY's local frame): the autopilot's EKF origin when it reports one
(GPS_GLOBAL_ORIGIN, asked for with MAV_CMD_REQUEST_MESSAGE until it answers); otherwise the
companion's ``origin_lla``, else the first usable solution, sent as SET_GPS_GLOBAL_ORIGIN
(every :data:`ORIGIN_RETRY_S` until the autopilot reports an origin back).  An origin the
autopilot reports replaces ours.
"""

from __future__ import annotations

import math
import time
from collections import Counter

import numpy as np

from coopnav_mav.core.enums import OUTPUTS
from coopnav_mav.core.frames import LocalFrame, ecef2lla
from coopnav_mav.core.fused import FusedState
from coopnav_mav.core.types import NavSolution
from coopnav_mav.link import navmsgs
from coopnav_mav.link.convert import unix_us_from_gps
from coopnav_mav.link.timesync import TimeSync
from coopnav_mav.link.transports import Link

DEFAULT_RATE_HZ = 10.0
MAX_AGE_S = 2.0  # no output extrapolated further than this from its epoch
ORIGIN_RETRY_S = 5.0
MSGID_GPS_GLOBAL_ORIGIN = 49
MAV_CMD_REQUEST_MESSAGE = 512


def parse_outputs(names) -> tuple[str, ...]:
    """``--output`` values (repeatable) as a tuple without ``none`` or repeats; ValueError
    for an unknown one or ``none`` with others."""
    out: list[str] = []
    for n in names:
        if n not in OUTPUTS:
            raise ValueError(f"unknown output {n!r} (choose from {', '.join(OUTPUTS)})")
        if n not in out:
            out.append(n)
    if "none" in out and len(out) > 1:
        raise ValueError("--output none cannot be combined with another output")
    return tuple(n for n in out if n != "none")


class NavOutputs:
    """The outputs on the UAV link (module docstring).  ``kinds``: from :func:`parse_outputs`;
    ``target_system``: the UAV autopilot's system id; ``origin_lla_deg``: the companion's
    configured origin (degrees, metres), if any; ``clock_ns``: the loop's clock."""

    def __init__(self, link: Link, kinds: tuple[str, ...], rate_hz: float = DEFAULT_RATE_HZ, *,
                 target_system: int = 1, origin_lla_deg=None, clock_ns=time.monotonic_ns):  # fmt: skip
        if not rate_hz > 0 or not math.isfinite(rate_hz):
            raise ValueError(f"output rate must be a positive number, got {rate_hz}")
        self.link = link
        self.m = link.codec.m
        self.kinds = kinds
        self.period_s = 1.0 / float(rate_hz)
        self.target_system = target_system
        self.clock_ns = clock_ns
        self.timesync = TimeSync()
        self.counters: Counter[str] = Counter()
        self.state: FusedState | None = None
        self.origin: LocalFrame | None = None
        self.origin_from_autopilot = False
        self._wanted_origin = None
        if origin_lla_deg is not None:
            lat, lon, h = origin_lla_deg
            self._wanted_origin = (math.radians(lat), math.radians(lon), float(h))
        self.reset_counter = 0
        self._next_t: float | None = None
        self._was_stopped = False
        self._next_origin_ns = 0

    @property
    def active(self) -> bool:
        return bool(self.kinds)

    # ------------------------------------------------------------------ input
    def on_solution(self, sol: NavSolution | None, snapshot) -> None:
        """An epoch's solution and its snapshot (None or not usable: outputs pause)."""
        if sol is None or not navmsgs.usable(sol) or snapshot is None:
            self.stop()
            return
        if self._was_stopped and self.state is None and self.counters["sent"]:
            self.reset_counter += 1  # the stream restarts after a pause
        self._was_stopped = False
        self.state = FusedState.of_epoch(sol, snapshot.P, snapshot.q_b2e_wxyz)
        if "odometry" in self.kinds and self.origin is None:
            lla = self._wanted_origin
            if lla is None:
                lla = tuple(float(v) for v in ecef2lla(sol.pos_ecef_m))
            self.origin = LocalFrame(*lla)
            self._next_origin_ns = 0  # send it now

    def stop(self) -> None:
        """No outputs until the next usable solution (the UAV link lost, a bad solution)."""
        self.state = None
        self._was_stopped = True

    def on_message(self, msg) -> None:
        """A pymavlink message from the UAV link (TIMESYNC, GPS_GLOBAL_ORIGIN)."""
        t = msg.get_type()
        if t == "TIMESYNC":
            reply = self.timesync.handle(self.m, msg, self.clock_ns())
            if reply is not None:
                self.link.send(reply)
        elif t == "GPS_GLOBAL_ORIGIN" and msg.get_srcSystem() == self.target_system:
            lla = (math.radians(msg.latitude * 1e-7), math.radians(msg.longitude * 1e-7),
                   msg.altitude * 1e-3)  # fmt: skip
            if self.origin is not None and not self.origin_from_autopilot:
                d = np.abs(np.array(lla[:2]) - (self.origin.lat0_rad, self.origin.lon0_rad))
                if np.any(d > 2e-9) or abs(lla[2] - self.origin.h0_m) > 2e-3:
                    self.reset_counter += 1  # its origin, not ours: the frame moves
            self.origin = LocalFrame(*lla)
            self.origin_from_autopilot = True

    # ------------------------------------------------------------------ the loop
    def tick(self) -> None:
        """TIMESYNC requests, and the origin's (call every loop)."""
        if not self.active:
            return
        now = self.clock_ns()
        req = self.timesync.request(self.m, now)
        if req is not None:
            self.link.send(req)
        if (
            "odometry" in self.kinds
            and not self.origin_from_autopilot
            and now >= self._next_origin_ns
        ):
            self._next_origin_ns = now + round(ORIGIN_RETRY_S * 1e9)
            m = self.m
            if self.origin is not None and self.state is not None:
                o = self.origin
                self.link.send(navmsgs.set_gps_global_origin_message(
                    m, (o.lat0_rad, o.lon0_rad, o.h0_m), target_system=self.target_system,
                    t_gps_s=self.state.t_gps_s))  # fmt: skip
                self.counters["set_gps_global_origin"] += 1
            self.link.send(m.MAVLink_command_long_message(
                self.target_system, 0, MAV_CMD_REQUEST_MESSAGE, 0, MSGID_GPS_GLOBAL_ORIGIN,
                0, 0, 0, 0, 0, 0))  # fmt: skip

    def on_time(self, t_gps_s: float) -> None:
        """The UAV's data have reached ``t_gps_s``: send what is due."""
        st = self.state
        if not self.active or st is None:
            return
        p = self.period_s
        due = (math.floor(t_gps_s / p - 0.5 + 1e-9) + 0.5) * p  # the newest instant <= t
        if self._next_t is not None and due < self._next_t - 1e-9:
            return
        self._next_t = due + p
        if due < st.epoch_t_gps_s - 1e-9 or due - st.epoch_t_gps_s > MAX_AGE_S:
            return
        self.send(st.at(due))

    def send(self, st: FusedState) -> None:
        m, link = self.m, self.link
        boot = self._boot_us(st.t_gps_s)
        stamp = boot if boot is not None else unix_us_from_gps(st.t_gps_s)
        if "gps-input" in self.kinds:
            link.send(navmsgs.gps_input_message(m, st))
            self.counters["gps-input"] += 1
        if "global-position-sensor" in self.kinds:
            link.send(navmsgs.global_position_sensor_message(
                m, st, target_system=self.target_system, time_usec=stamp,
                processing_time_us=self._age_us(boot)))  # fmt: skip
            self.counters["global-position-sensor"] += 1
        if "odometry" in self.kinds and self.origin is not None:
            link.send(navmsgs.odometry_message(m, st, self.origin, time_usec=stamp,
                                               reset_counter=self.reset_counter))  # fmt: skip
            self.counters["odometry"] += 1
        self.counters["sent"] += 1

    def _boot_us(self, t_gps_s: float) -> int | None:
        """``t_gps_s`` in the autopilot's boot clock (us), from its SYSTEM_TIME."""
        off = self.link.codec.session.boot_offset.get(self.target_system)
        return None if off is None else max(0, round((t_gps_s - off) * 1e6))

    def _age_us(self, boot_us: int | None) -> int:
        """How old the instant ``boot_us`` is now, in the autopilot's clock (0: unknown)."""
        now = self.timesync.remote_ns(self.clock_ns())
        if now is None or boot_us is None:
            return 0
        return max(0, round(now * 1e-3) - boot_us)
