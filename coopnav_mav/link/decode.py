"""MAVLink frames -> the core's dataclasses (and the link's own messages), validated.

A frame whose values are unusable is dropped and counted by reason in ``counters``:
non-finite numbers (``nonfinite``), values outside physical ranges (``out_of_range``),
``time_boot_ms`` before the sender's SYSTEM_TIME (``no_time_ref``), observations that do
not fit their epoch (``epoch_mismatch``), epochs that never completed (``incomplete_epoch``)
and payloads pymavlink cannot decode (``bad_payload``).  State between frames lives in the
:class:`~coopnav_mav.link.session.ReceiveSession`; everything here is a translation.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from types import ModuleType

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core import types as ct
from coopnav_mav.core.enums import (
    EPOCH_ACTIONS,
    FIX_STATES,
    SIM_CLOCKS,
    SIM_STATES,
    STRATEGIES,
    SYSTEMS,
    VEHICLES,
    NavHealth,
)
from coopnav_mav.core.types import SimStatus
from coopnav_mav.link import convert as cv
from coopnav_mav.link.framing import Frame
from coopnav_mav.link.layouts import Layouts
from coopnav_mav.link.messages import EpochAck
from coopnav_mav.link.session import ReceiveSession

MAX_GPS_FIX_TYPE = 8  # GPS_FIX_TYPE_PPP


class Decoder:
    """Frames of one link -> items.  ``vehicles`` maps system ids to vehicle names."""

    def __init__(
        self,
        module: ModuleType,
        layouts: Layouts,
        session: ReceiveSession,
        vehicles: dict[int, str],
        counters: Counter,
    ):
        self.m = module
        self.lay = layouts
        self.session = session
        self.vehicles = vehicles
        self.counters = counters
        self._mav = module.MAVLink(None)  # generic decoding (no key: framing checked it)
        self._mav.robust_parsing = True
        L = layouts
        self._read_imu = L.HIL_SENSOR.read  # the 100 Hz stream: bound once
        self._imu_interval = session.imu_interval
        # the last COOPNAV_UWB_SIGNAL per (system, beacon): its range's key and powers
        self._uwb_sig: dict[tuple[int, int], tuple[tuple[int, int], float, float]] = {}
        self._handlers: dict[int, Callable[[Frame], list]] = {
            L.HIL_SENSOR.msgid: self._imu,
            L.ATTITUDE.msgid: self._attitude,
            L.COOPNAV_GNSS_EPOCH.msgid: self._epoch,
            L.COOPNAV_GNSS_OBS.msgid: self._obs,
            L.GPS_RAW_INT.msgid: self._fix,
            L.RANGING_BEACON.msgid: self._uwb,
            L.COOPNAV_UWB_SIGNAL.msgid: self._uwb_signal,
            L.GLOBAL_POSITION_INT.msgid: self._vehicle,
            L.POSITION_TARGET_GLOBAL_INT.msgid: self._target,
            L.COOPNAV_TRUTH.msgid: self._truth,
            L.COOPNAV_NAV_SOLUTION.msgid: self._nav,
            L.COOPNAV_PLANNER_STATUS.msgid: self._planner,
            L.COOPNAV_EPOCH_ACK.msgid: self._ack,
            L.COOPNAV_SIM_STATUS.msgid: self._sim_status,
            module.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            module.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
        }

    def decode(self, frame: Frame) -> list:
        """Items carried by one frame: core dataclasses, link dataclasses, or a pymavlink
        message object for anything else (an empty list if it was dropped or only updated
        the session, e.g. the first obs of an epoch)."""
        h = self._handlers.get(frame.msgid)
        if h is not None:
            return h(frame)
        msg = self.message(frame)
        return [] if msg is None else [msg]

    def message(self, frame: Frame):
        """The frame as a pymavlink message object (None, counted, if it will not decode)."""
        try:
            return self._mav.decode(bytearray(frame.raw))
        except Exception:  # pymavlink raises MAVError or struct.error on odd payloads
            self.counters["bad_payload"] += 1
            return None

    def vehicle(self, sysid: int) -> str:
        return self.vehicles.get(sysid, f"sys{sysid}")

    def _bad(self, reason: str) -> list:
        self.counters[reason] += 1
        return []

    # ------------------------------------------------------------------ sensors
    def _imu(self, fr: Frame) -> list:
        t_us, ax, ay, az, gx, gy, gz, _updated = self._read_imu(fr.payload)
        if not cv.finite(ax, ay, az, gx, gy, gz):
            return self._bad("nonfinite")
        if (
            max(abs(ax), abs(ay), abs(az)) > cv.MAX_ACCEL_MPS2
            or max(abs(gx), abs(gy), abs(gz)) > cv.MAX_GYRO_RPS
            or t_us == 0
        ):
            return self._bad("out_of_range")
        t = cv.gps_from_unix_us(t_us)
        dt = self._imu_interval(fr.sysid, t)
        if dt is None:
            return self._bad("out_of_range")  # time going backwards: a stale or replayed frame
        return [
            ct.ImuSample(
                t, dt, np.array((ax, ay, az)), np.array((gx, gy, gz)), self.vehicle(fr.sysid)
            )
        ]

    def _attitude(self, fr: Frame) -> list:
        """ATTITUDE -> AttitudeReport of the sender's vehicle (its time from SYSTEM_TIME;
        the rates are checked but not kept: the report has none).  The report's accuracy
        is :class:`~coopnav_mav.core.types.AttitudeReport`'s default: ATTITUDE carries none."""
        boot, roll, pitch, yaw, p, q, r = self.lay.ATTITUDE.read(fr.payload)
        if not cv.finite(roll, pitch, yaw, p, q, r):
            return self._bad("nonfinite")
        if not cv.attitude_ok(roll, pitch, yaw) or max(abs(p), abs(q), abs(r)) > cv.MAX_GYRO_RPS:
            return self._bad("out_of_range")
        t = self.session.t_from_boot_ms(fr.sysid, boot)
        if t is None:
            return self._bad("no_time_ref")  # SYSTEM_TIME not seen yet from this system
        return [ct.AttitudeReport(t, self.vehicle(fr.sysid), roll, pitch, yaw)]

    def _epoch(self, fr: Frame) -> list:
        t, seq, rx, count = self.lay.COOPNAV_GNSS_EPOCH.read(fr.payload)
        if not math.isfinite(t):
            return self._bad("nonfinite")
        if rx >= len(VEHICLES) or t <= 0.0:
            return self._bad("out_of_range")
        ep = self.session.open_epoch(fr.sysid, rx, t, seq, count)
        return [] if ep is None else [ep]

    def _obs(self, fr: Frame) -> list:
        v = self.lay.COOPNAV_GNSS_OBS.read(fr.payload)
        t, seq, rx, idx, count, g, sv, fl = v[:8]
        nums, fl2, nums2 = v[8:20], v[20], v[21:]
        row, reject = None, ""
        if not cv.finite(t, *nums) or math.isnan(nums2[-1]) or any(map(math.isinf, nums2)):
            reject = "nonfinite"
        elif not _obs_ok(g, sv, nums) or not _f2_ok(nums2):
            reject = "out_of_range"
        else:
            row = (cv.sat_name(g, sv), fl, fl2, nums + nums2)
        ep = self.session.add_obs(fr.sysid, rx, seq, count, idx, row, reject)
        return [] if ep is None else [ep]

    def _fix(self, fr: Frame) -> list:
        v = self.lay.GPS_RAW_INT.read(fr.payload)
        t_us, fix, lat, lon, alt, eph, epv, vel, cog, nsat, alt_e, hacc, vacc, _va = v
        if not cv.lat_lon_e7_ok(lat, lon) or fix > MAX_GPS_FIX_TYPE or t_us == 0:
            return self._bad("out_of_range")
        h = (alt_e if alt_e != 0 else alt) * cv.MM
        if not cv.alt_ok(h):
            return self._bad("out_of_range")
        lat_r, lon_r = cv.rad_from_e7(lat), cv.rad_from_e7(lon)
        if fix < 2 and lat == 0 and lon == 0:  # no fix: no position
            pos = np.full(3, np.nan)
        else:
            pos = frames.lla2ecef(lat_r, lon_r, h)
        if vel != cv.U16_MAX and cog != cv.U16_MAX:
            c = math.radians(cog * cv.CDEG)
            v_enu = (vel * cv.CM * math.sin(c), vel * cv.CM * math.cos(c), 0.0)
        else:
            v_enu = (0.0, 0.0, 0.0)
        hd = eph * 0.01 if eph != cv.U16_MAX else math.nan  # HDOP x 100
        vd = epv * 0.01 if epv != cv.U16_MAX else math.nan
        return [
            ct.StandaloneFix(
                t_gps_s=cv.gps_from_unix_us(t_us),
                vehicle=self.vehicle(fr.sysid),
                fix_type=int(fix),
                pos_ecef_m=pos,
                vel_ecef_mps=frames.R_enu2ecef(lat_r, lon_r) @ np.array(v_enu),
                clock_bias_m=math.nan,  # GPS_RAW_INT does not carry it
                pdop=math.hypot(hd, vd),
                hdop=hd,
                vdop=vd,
                hacc_m=cv.m_from_mm(hacc),
                vacc_m=cv.m_from_mm(vacc),
                num_sats=int(nsat) if nsat != cv.U8_MAX else 0,
            )
        ]

    def _uwb_signal(self, fr: Frame) -> list:
        """The radio's powers of the range that follows (kept until its RANGING_BEACON)."""
        t_us, bid, seq, rx, fp = self.lay.COOPNAV_UWB_SIGNAL.read(fr.payload)
        if (math.isfinite(rx) and not -200.0 < rx < 50.0) or (
            math.isfinite(fp) and not -200.0 < fp < 50.0
        ):
            return self._bad("out_of_range")
        self._uwb_sig[(fr.sysid, int(bid))] = ((int(t_us), int(seq)), float(rx), float(fp))
        return []

    def _uwb(self, fr: Frame) -> list:
        """A range; its powers are those of the COOPNAV_UWB_SIGNAL just before it with the
        same time, beacon and sequence (NaN without one: an older sender's SIGNAL_POOR
        flag is not read -- the filter judges from the powers)."""
        v = self.lay.RANGING_BEACON.read(fr.payload)
        t_us, bid, rng, lat, lon, alt, alt_type, hacc, vacc, _f, racc, seq, _status = v
        if not math.isfinite(alt):
            return self._bad("nonfinite")
        if (
            rng == cv.U32_MAX
            or rng * cv.MM > cv.MAX_RANGE_M
            or not cv.lat_lon_e7_ok(lat, lon)
            or not cv.alt_ok(alt)
            or alt_type != cv.RANGING_BEACON_ALT_TYPE_WGS84  # MSL would need a geoid model
            or t_us == 0
        ):
            return self._bad("out_of_range")
        rx = fp = math.nan
        sig = self._uwb_sig.pop((fr.sysid, int(bid)), None)
        if sig is not None and sig[0] == (int(t_us), int(seq)):
            _, rx, fp = sig
        return [
            ct.UwbRange(
                t_gps_s=cv.gps_from_unix_us(t_us),
                range_m=rng * cv.MM,
                range_sigma_m=cv.m_from_mm(racc),
                anchor_pos_ecef_m=cv.ecef_from_e7(lat, lon, alt),
                anchor_hacc_m=cv.m_from_mm(hacc),
                anchor_vacc_m=cv.m_from_mm(vacc),
                anchor_id=int(bid),
                rx_power_dbm=rx,
                fp_power_dbm=fp,
            )
        ]

    # ------------------------------------------------------------------ vehicle state
    def _vehicle(self, fr: Frame) -> list:
        v = self.lay.GLOBAL_POSITION_INT.read(fr.payload)
        boot, lat, lon, alt, _rel, vx, vy, vz, _hdg = v
        if not cv.lat_lon_e7_ok(lat, lon) or not cv.alt_ok(alt * cv.MM):
            return self._bad("out_of_range")
        s = self.session
        t = s.t_from_boot_ms(fr.sysid, boot)
        if t is None:
            return self._bad("no_time_ref")  # SYSTEM_TIME not seen yet from this system
        lat_r, lon_r = cv.rad_from_e7(lat), cv.rad_from_e7(lon)
        mode, armed = s.mode(fr.sysid)
        return [
            ct.VehicleState(
                t_gps_s=t,
                vehicle=self.vehicle(fr.sysid),
                pos_ecef_m=frames.lla2ecef(lat_r, lon_r, alt * cv.MM),
                vel_ecef_mps=frames.R_ned2ecef(lat_r, lon_r)
                @ np.array((vx * cv.CM, vy * cv.CM, vz * cv.CM)),
                mode=mode,
                armed=armed,
                target_pos_ecef_m=s.target(fr.sysid),
            )
        ]

    def _target(self, fr: Frame) -> list:
        _boot, _frame, _mask, lat, lon, alt = self.lay.POSITION_TARGET_GLOBAL_INT.read(fr.payload)
        if not math.isfinite(alt):
            return self._bad("nonfinite")
        if not cv.lat_lon_e7_ok(lat, lon) or not cv.alt_ok(alt):
            return self._bad("out_of_range")
        self.session.targets[fr.sysid] = cv.ecef_from_e7(lat, lon, alt)
        return []

    def _heartbeat(self, fr: Frame) -> list:
        msg = self.message(fr)
        if msg is None:
            return []
        m = self.m
        if msg.autopilot == m.MAV_AUTOPILOT_ARDUPILOTMEGA and msg.type == m.MAV_TYPE_GROUND_ROVER:
            self.session.modes[fr.sysid] = cv.rover_mode(msg.custom_mode, msg.base_mode)
        return [msg]

    def _system_time(self, fr: Frame) -> list:
        msg = self.message(fr)
        if msg is None:
            return []
        self.session.set_time_ref(fr.sysid, msg.time_unix_usec, msg.time_boot_ms)
        return [msg]

    def _truth(self, fr: Frame) -> list:
        v = self.lay.COOPNAV_TRUTH.read(fr.payload)
        if not cv.finite(v[0], *v[2:]):
            return self._bad("nonfinite")
        if v[1] >= len(VEHICLES):
            return self._bad("out_of_range")
        return [
            ct.Truth(
                t_gps_s=v[0],
                vehicle=VEHICLES[v[1]],
                pos_ecef_m=np.array(v[2:5]),
                vel_ecef_mps=np.array(v[5:8]),
                q_b2e_wxyz=np.array(v[8:12]),
                clock_bias_m=v[12],
                clock_drift_mps=v[13],
            )
        ]

    # ------------------------------------------------------------------ companion and lockstep
    def _nav(self, fr: Frame) -> list:
        v = self.lay.COOPNAV_NAV_SOLUTION.read(fr.payload)
        if not cv.finite(*v[0:1], *v[2:15]):  # pdop/uwb fields may be NaN ("invalid")
            return self._bad("nonfinite")
        if not cv.MIN_POS_RADIUS_M**2 < v[2] ** 2 + v[3] ** 2 + v[4] ** 2 < cv.MAX_POS_RADIUS_M**2:
            return self._bad("out_of_range")
        ee, en, eu, nn, nu, uu = v[8:14]
        if min(ee, nn, uu) < 0.0:
            return self._bad("out_of_range")
        return [
            ct.NavSolution(
                t_gps_s=v[0],
                epoch_seq=v[1],
                pos_ecef_m=np.array(v[2:5]),
                vel_ecef_mps=np.array(v[5:8]),
                pos_cov_enu_m2=np.array(((ee, en, eu), (en, nn, nu), (eu, nu, uu))),
                clock_bias_m=v[14],
                pdop_gnss=v[15],
                pdop_aug=v[16],
                uwb_residual_m=v[17],
                uwb_test_ratio=v[18],
                num_sats_used=v[19],
                num_sats_gated=v[20],
                health=NavHealth(v[21]),
                **_relative(v[22:]),
            )
        ]

    def _planner(self, fr: Frame) -> list:
        v = self.lay.COOPNAV_PLANNER_STATUS.read(fr.payload)
        t, seq, strat, flags, tx, ty, tz, ko, pd = v
        if not cv.finite(t, tx, ty, tz, ko):
            return self._bad("nonfinite")
        if strat >= len(STRATEGIES) or ko < 0.0:
            return self._bad("out_of_range")
        tgt = np.array((tx, ty, tz)) if flags & cv.PlannerFlags.TARGET_VALID else None
        active = bool(flags & cv.PlannerFlags.KEEPOUT_ACTIVE)
        return [ct.PlannerStatus(t, seq, STRATEGIES[strat], tgt, ko, pd, active)]

    def _ack(self, fr: Frame) -> list:
        t, seq, ts, tc, action = self.lay.COOPNAV_EPOCH_ACK.read(fr.payload)
        if not math.isfinite(t):
            return self._bad("nonfinite")
        if action >= len(EPOCH_ACTIONS):
            return self._bad("out_of_range")
        return [EpochAck(t, seq, EPOCH_ACTIONS[action], ts, tc)]

    def _sim_status(self, fr: Frame) -> list:
        t, seq, timeout, clock, state = self.lay.COOPNAV_SIM_STATUS.read(fr.payload)
        if not cv.finite(t, timeout):
            return self._bad("nonfinite")
        if clock >= len(SIM_CLOCKS) or state >= len(SIM_STATES):
            return self._bad("out_of_range")
        return [SimStatus(t, seq, SIM_CLOCKS[clock], SIM_STATES[state], timeout)]


def _relative(v: tuple) -> dict:
    """NavSolution's relative-solution fields from ``(fix_state, fixed_count, fix_ratio,
    baseline E, N, U)``: none for a single solution (zeros on the wire), nor for a state
    or baseline that cannot be."""
    state, count, ratio, *b = v
    if not 0 < state < len(FIX_STATES) or not cv.finite(*b):
        return {}
    return {"fix_state": FIX_STATES[state], "fixed_count": int(count),
            "fix_ratio": float(ratio), "baseline_enu_m": np.array(b, dtype=float)}  # fmt: skip


def _f2_ok(nums2: tuple) -> bool:
    """The second band of one observation is absent (wavelength 0) or every number of it is
    physically possible or NaN (not tracked)."""
    pr, _cp, dop, cn0, lam = nums2
    if lam == 0.0:
        return True
    return (
        cv.MIN_WAVELENGTH_M < lam < cv.MAX_WAVELENGTH_M
        and (math.isnan(pr) or cv.MIN_PSEUDORANGE_M < pr < cv.MAX_PSEUDORANGE_M)
        and (math.isnan(dop) or abs(dop) < cv.MAX_DOPPLER_HZ)
        and (math.isnan(cn0) or 0.0 <= cn0 < cv.MAX_CN0_DBHZ)
    )


def _obs_ok(g: int, sv: int, nums: tuple) -> bool:
    """Every number of one observation is physically possible."""
    pr, _cp, dop, cn0, lam, x, y, z, vx, vy, vz, clk = nums
    return (
        g < len(SYSTEMS)
        and 1 <= sv <= 99
        and cv.MIN_PSEUDORANGE_M < pr < cv.MAX_PSEUDORANGE_M
        and abs(dop) < cv.MAX_DOPPLER_HZ
        and 0.0 <= cn0 < cv.MAX_CN0_DBHZ
        and cv.MIN_WAVELENGTH_M < lam < cv.MAX_WAVELENGTH_M
        and cv.MIN_SAT_RADIUS_M**2 < x * x + y * y + z * z < cv.MAX_SAT_RADIUS_M**2
        and vx * vx + vy * vy + vz * vz < cv.MAX_SAT_SPEED_MPS**2
        and abs(clk) < cv.MAX_SAT_CLOCK_M
    )
