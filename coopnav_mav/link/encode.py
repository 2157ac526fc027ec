"""The core's dataclasses (and the link's own messages) -> MAVLink payloads.

Mapping (precision is what the wire keeps):

===================  ==========================================================  ===========
item                 MAVLink                                                     precision
===================  ==========================================================  ===========
ImuSample            HIL_SENSOR (accel m/s^2, gyro rad/s, body FRD)              1 us, f32
AttitudeReport       ATTITUDE (roll/pitch/yaw rad against NED; body rates from   1 ms, f32
                     consecutive reports, see ``Encoder._attitude``)
GnssEpoch            COOPNAV_GNSS_EPOCH header + ``count`` x COOPNAV_GNSS_OBS     exact (f64)
                     (the second band in the OBS extension fields, zero for a
                     single-frequency epoch: the same bytes as without them)
StandaloneFix        GPS_RAW_INT (lat/lon degE7, alt_ellipsoid mm, eph/epv =     ~1 cm
                     HDOP/VDOP x100, h_acc/v_acc mm, ground speed + course)
UwbRange             COOPNAV_UWB_SIGNAL (the radio's total and first-path        f32 dBm
                     powers, when it gives them) + RANGING_BEACON (range mm;     1 mm, ~1 cm
                     beacon = anchor lat/lon/alt WGS-84; hacc/vacc/
                     range_accuracy mm; SIGNAL_POOR when RX - FP > 6 dB)
VehicleState         GLOBAL_POSITION_INT (+ POSITION_TARGET_GLOBAL_INT target)   ~1 cm, 1 ms
Truth                COOPNAV_TRUTH                                               f64 / f32
UgvGoto              SET_POSITION_TARGET_GLOBAL_INT (position only)              ~1 cm
UgvHold, EpochAck    COOPNAV_EPOCH_ACK
NavSolution          COOPNAV_NAV_SOLUTION
PlannerStatus        COOPNAV_PLANNER_STATUS
SimStatus            COOPNAV_SIM_STATUS
===================  ==========================================================  ===========

The decoder (:mod:`~coopnav_mav.link.decode`) is the inverse; a VehicleState's mode and
arming travel in the sender's HEARTBEAT, its time (and an AttitudeReport's) through
SYSTEM_TIME.  An item that cannot be sent (no position yet, a non-finite range, an angle
out of range) is counted ``tx_invalid`` and skipped.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core import types as ct
from coopnav_mav.core.enums import (
    EPOCH_ACTIONS,
    FIX_STATES,
    SIM_CLOCKS,
    SIM_STATES,
    STRATEGIES,
    VEHICLES,
)
from coopnav_mav.core.ins import body_rate_from_euler
from coopnav_mav.core.types import SimStatus
from coopnav_mav.link import convert as cv
from coopnav_mav.link.layouts import Layouts
from coopnav_mav.link.messages import EpochAck

Part = tuple[int, int, bytes]
"""``(msgid, crc_extra, payload)`` of one message, what ``FrameBuilder.build`` takes."""

MAX_OBS_PER_EPOCH = 255  # COOPNAV_GNSS_EPOCH.count is a uint8
_NO_F2 = (0, 0.0, 0.0, 0.0, 0.0, 0.0)  # an observation without a second band


class Encoder:
    """Items -> payloads for one link.  ``sysids`` maps vehicle names to system ids (the
    UGV's is the target of commands); ``boot_t_gps_s`` is the GPS time at which this side's
    ``time_boot_ms`` is zero; ``home_h_m`` the reference of GLOBAL_POSITION_INT's
    ``relative_alt``."""

    def __init__(
        self,
        module: ModuleType,
        layouts: Layouts,
        sysids: dict[str, int],
        counters: Counter,
        boot_t_gps_s: float = 0.0,
    ):
        self.lay = layouts
        self.sysids = sysids
        self.counters = counters
        self.boot_t_gps_s = float(boot_t_gps_s)
        self.home_h_m: float | None = None
        self._pmav = module.MAVLink(None)  # generic encoding (payload extraction)
        self._rb_seq = 0  # RANGING_BEACON.sequence
        self._att_last: dict[str, tuple[float, tuple[float, float, float]]] = {}
        self._encoders: dict[type, Callable[[Any], list[Part]]] = {
            ct.ImuSample: self._imu,
            ct.AttitudeReport: self._attitude,
            ct.GnssEpoch: self._epoch,
            ct.StandaloneFix: self._fix,
            ct.UwbRange: self._uwb,
            ct.VehicleState: self._vehicle,
            ct.Truth: self._truth,
            ct.UgvGoto: self._goto,
            ct.UgvHold: self._hold,
            ct.NavSolution: self._nav,
            ct.PlannerStatus: self._planner,
            EpochAck: self._ack,
            SimStatus: self._sim_status,
        }

    def encode(self, item: Any) -> list[Part]:
        """The parts of one event, command or link message."""
        return self._encoders[type(item)](item)

    def encode_message(self, msg) -> Part:
        """The part of a pymavlink message object (any message of the dialect)."""
        buf = msg.pack(self._pmav)
        return msg.get_msgId(), msg.crc_extra, bytes(buf[10 : 10 + buf[1]])

    def boot_ms(self, t_gps_s: float) -> int:
        return cv.boot_ms(t_gps_s, self.boot_t_gps_s)

    def _skip(self) -> list[Part]:
        self.counters["tx_invalid"] += 1
        return []

    # ------------------------------------------------------------------ sensors
    def _imu(self, e: ct.ImuSample) -> list[Part]:
        f = e.f_b_mps2
        w = e.w_ib_b_rps
        vals = (cv.unix_us_from_gps(e.t_gps_s), float(f[0]), float(f[1]), float(f[2]))
        vals += (float(w[0]), float(w[1]), float(w[2]), cv.HIL_SENSOR_ACCEL_GYRO)
        return [self.lay.HIL_SENSOR.write(vals)]

    def _attitude(self, e: ct.AttitudeReport) -> list[Part]:
        """ATTITUDE of an attitude report.  The report has no rates; ATTITUDE's
        ``rollspeed``/``pitchspeed``/``yawspeed`` are the body rates (FRD, rad/s) of the
        change since the previous report of the same vehicle, ``p, q, r`` of
        ``(euler_k - euler_{k-1}) / dt`` by the 3-2-1 kinematics at ``euler_k`` (yaw change
        wrapped; a backward difference, so they lag by ``dt / 2``), and zeros for the first
        report, after a gap of more than ``MAX_ATTITUDE_RATE_GAP_S`` or a time going back.
        Angles outside ATTITUDE's ranges or non-finite: ``tx_invalid``."""
        eul = (float(e.roll_rad), float(e.pitch_rad), float(e.yaw_rad))
        if not cv.finite(*eul) or not cv.attitude_ok(*eul):
            return self._skip()
        prev = self._att_last.get(e.vehicle)
        self._att_last[e.vehicle] = (e.t_gps_s, eul)
        rates = (0.0, 0.0, 0.0)
        if prev is not None and 0.0 < e.t_gps_s - prev[0] <= cv.MAX_ATTITUDE_RATE_GAP_S:
            dt = e.t_gps_s - prev[0]
            d = [(a - b) / dt for a, b in zip(eul, prev[1], strict=True)]
            d[2] = cv.wrap_pi(eul[2] - prev[1][2]) / dt
            rates = tuple(body_rate_from_euler(np.array([eul]), np.array([d]))[0].tolist())
        return [self.lay.ATTITUDE.write((self.boot_ms(e.t_gps_s), *eul, *rates))]

    def _epoch(self, e: ct.GnssEpoch) -> list[Part]:
        rx = VEHICLES.index(e.vehicle)
        n = e.n
        if n > MAX_OBS_PER_EPOCH:
            raise ValueError(f"a GNSS epoch holds at most {MAX_OBS_PER_EPOCH} observations")
        seq = int(e.epoch_seq) & cv.U32_MAX
        out = [self.lay.COOPNAV_GNSS_EPOCH.write((e.t_gps_s, seq, rx, n))]
        if n == 0:
            return out
        lock, slip = int(cv.ObsFlags.LOCK), int(cv.ObsFlags.SLIP)
        flags = np.where(e.lock, lock, 0) | np.where(e.slip, slip, 0)
        cols = np.column_stack(
            (
                e.pseudorange_m,
                e.carrier_cycles,
                e.doppler_hz,
                e.cn0_dbhz,
                e.wavelength_m,
                e.sat_pos_ecef_m,
                e.sat_vel_ecef_mps,
                e.sat_clock_m,
            )
        ).tolist()
        write = self.lay.COOPNAV_GNSS_OBS.write
        head = (e.t_gps_s, seq, rx)
        f2 = self._epoch_f2(e, n)
        for i, (sat, fl, row, r2) in enumerate(
            zip(e.sat_ids, flags.tolist(), cols, f2, strict=True)
        ):
            g, sv = cv.sat_fields(sat)
            out.append(write(head + (i, n, g, sv, fl, *row, *r2)))
        return out

    @staticmethod
    def _epoch_f2(e: ct.GnssEpoch, n: int) -> list[tuple]:
        """Per observation ``(flags_f2, pseudorange_f2, carrier_phase_f2, doppler_f2, cn0_f2,
        wavelength_f2)``: all zero where there is no second band (so MAVLink 2 trims them)."""
        if not e.dual_frequency:
            return [_NO_F2] * n
        lock, slip = int(cv.ObsFlags.LOCK), int(cv.ObsFlags.SLIP)
        lam = np.asarray(e.wavelength_f2_m, dtype=float)
        has = np.isfinite(lam) & (lam > 0)
        flags = np.where(e.lock_f2, lock, 0) | np.where(e.slip_f2, slip, 0)
        cols = np.column_stack(
            (e.pseudorange_f2_m, e.carrier_f2_cycles, e.doppler_f2_hz, e.cn0_f2_dbhz, lam)
        )
        rows = zip(has.tolist(), flags.tolist(), cols.tolist(), strict=True)
        return [(fl, *row) if ok else _NO_F2 for ok, fl, row in rows]

    def _fix(self, e: ct.StandaloneFix) -> list[Part]:
        fix_type = int(e.fix_type)
        if np.all(np.isfinite(e.pos_ecef_m)):
            lat, lon, h = cv.geodetic(e.pos_ecef_m)
            lat_e7, lon_e7 = cv.e7(lat), cv.e7(lon)
            v = e.vel_ecef_mps if np.all(np.isfinite(e.vel_ecef_mps)) else np.zeros(3)
            ve, vn, _vu = (v @ frames.R_enu2ecef(lat, lon)).tolist()
        else:  # no position: zeros, as ArduPilot sends before its first fix
            lat_e7 = lon_e7 = 0
            h = ve = vn = 0.0
            fix_type = min(fix_type, 1)
        vals = (
            cv.unix_us_from_gps(e.t_gps_s),
            fix_type,
            lat_e7,
            lon_e7,
            round(h * 1000),
            cv.u16(e.hdop * 100),
            cv.u16(e.vdop * 100),
            cv.u16(math.hypot(ve, vn) * 100),
            cv.course_cdeg(ve, vn),
            min(e.num_sats, cv.U8_MAX - 1),
            round(h * 1000),
            cv.u32(e.hacc_m * 1000),
            cv.u32(e.vacc_m * 1000),
            0,
        )
        return [self.lay.GPS_RAW_INT.write(vals)]

    def _uwb(self, e: ct.UwbRange) -> list[Part]:
        if not np.all(np.isfinite(e.anchor_pos_ecef_m)) or not math.isfinite(e.range_m):
            return self._skip()
        lat_e7, lon_e7, h = cv.lla_e7(e.anchor_pos_ecef_m)
        self._rb_seq = (self._rb_seq + 1) & cv.U8_MAX
        t_us = cv.unix_us_from_gps(e.t_gps_s)
        bid = int(e.anchor_id) & cv.U16_MAX
        parts = []
        poor = 0
        if math.isfinite(e.rx_power_dbm) or math.isfinite(e.fp_power_dbm):
            sig = (t_us, bid, self._rb_seq, float(e.rx_power_dbm), float(e.fp_power_dbm))
            parts.append(self.lay.COOPNAV_UWB_SIGNAL.write(sig))
            if e.rx_power_dbm - e.fp_power_dbm > cv.SIGNAL_POOR_DB:
                poor = cv.RANGING_BEACON_STATUS_SIGNAL_POOR
        vals = (
            t_us,
            bid,
            cv.u32(e.range_m * 1000),
            lat_e7,
            lon_e7,
            h,
            cv.RANGING_BEACON_ALT_TYPE_WGS84,
            cv.u32(e.anchor_hacc_m * 1000),
            cv.u32(e.anchor_vacc_m * 1000),
            cv.UWB_CARRIER_MHZ,
            cv.u32(e.range_sigma_m * 1000),
            self._rb_seq,
            poor,
        )
        parts.append(self.lay.RANGING_BEACON.write(vals))
        return parts

    def _vehicle(self, e: ct.VehicleState) -> list[Part]:
        if not np.all(np.isfinite(e.pos_ecef_m)):
            return self._skip()  # no fix yet: nothing to report
        lat, lon, h = cv.geodetic(e.pos_ecef_m)
        v = np.asarray(e.vel_ecef_mps) if np.all(np.isfinite(e.vel_ecef_mps)) else np.zeros(3)
        vn, ve, vd = (frames.R_ned2ecef(lat, lon).T @ v).tolist()
        boot = self.boot_ms(e.t_gps_s)
        vals = (
            boot,
            cv.e7(lat),
            cv.e7(lon),
            round(h * 1000),
            round((h - (self.home_h_m or 0.0)) * 1000),
            cv.i16(vn * 100),
            cv.i16(ve * 100),
            cv.i16(vd * 100),
            cv.course_cdeg(ve, vn),
        )
        out = [self.lay.GLOBAL_POSITION_INT.write(vals)]
        tgt = e.target_pos_ecef_m
        if tgt is not None and np.all(np.isfinite(tgt)):
            t_vals = (boot, cv.MAV_FRAME_GLOBAL_INT, cv.TYPE_MASK_POSITION_ONLY, *cv.lla_e7(tgt))
            out.append(self.lay.POSITION_TARGET_GLOBAL_INT.write(t_vals))
        return out

    def _truth(self, e: ct.Truth) -> list[Part]:
        p = e.pos_ecef_m
        v = e.vel_ecef_mps
        q = e.q_b2e_wxyz
        vals = (e.t_gps_s, VEHICLES.index(e.vehicle), float(p[0]), float(p[1]), float(p[2]))
        vals += (float(v[0]), float(v[1]), float(v[2]), float(q[0]), float(q[1]))
        vals += (float(q[2]), float(q[3]), float(e.clock_bias_m), float(e.clock_drift_mps))
        return [self.lay.COOPNAV_TRUTH.write(vals)]

    # ------------------------------------------------------------------ commands
    def _goto(self, e: ct.UgvGoto) -> list[Part]:
        if not np.all(np.isfinite(e.target_pos_ecef_m)):
            raise ValueError(f"UgvGoto target is not finite: {e.target_pos_ecef_m}")
        vals = (self.boot_ms(e.t_gps_s), self.sysids.get("ugv", 2), 1, cv.MAV_FRAME_GLOBAL_INT)
        vals += (cv.TYPE_MASK_POSITION_ONLY, *cv.lla_e7(e.target_pos_ecef_m))
        return [self.lay.SET_POSITION_TARGET_GLOBAL_INT.write(vals)]

    def _hold(self, e: ct.UgvHold) -> list[Part]:
        return self._ack(EpochAck(e.t_gps_s, e.epoch_seq, "hold", self.sysids.get("ugv", 2)))

    def _ack(self, e: EpochAck) -> list[Part]:
        vals = (e.t_gps_s, int(e.epoch_seq) & cv.U32_MAX, e.target_system, e.target_component)
        vals += (EPOCH_ACTIONS.index(e.action),)
        return [self.lay.COOPNAV_EPOCH_ACK.write(vals)]

    # ------------------------------------------------------------------ companion outputs
    def _nav(self, e: ct.NavSolution) -> list[Part]:
        p = e.pos_ecef_m
        v = e.vel_ecef_mps
        c = np.asarray(e.pos_cov_enu_m2)
        vals = (e.t_gps_s, int(e.epoch_seq) & cv.U32_MAX, float(p[0]), float(p[1]), float(p[2]))
        vals += (float(v[0]), float(v[1]), float(v[2]))
        vals += tuple(c[np.triu_indices(3)].tolist())
        vals += (float(e.clock_bias_m), e.pdop_gnss, e.pdop_aug, e.uwb_residual_m)
        vals += (
            e.uwb_test_ratio,
            min(e.num_sats_used, cv.U8_MAX),
            min(e.num_sats_gated, cv.U8_MAX),
        )
        vals += (int(e.health) & cv.U8_MAX,)
        vals += self._relative(e)
        return [self.lay.COOPNAV_NAV_SOLUTION.write(vals)]

    @staticmethod
    def _relative(e: ct.NavSolution) -> tuple:
        """``(fix_state, fixed_count, fix_ratio, baseline E, N, U)``: zeros for a single
        solution (so MAVLink 2 trims them: the bytes of a solution without them)."""
        if e.fix_state not in FIX_STATES[1:] or not np.all(np.isfinite(e.baseline_enu_m)):
            return (0, 0, 0.0, 0.0, 0.0, 0.0)
        b = np.asarray(e.baseline_enu_m, dtype=float)
        return (FIX_STATES.index(e.fix_state), min(int(e.fixed_count), cv.U8_MAX),
                float(e.fix_ratio), float(b[0]), float(b[1]), float(b[2]))  # fmt: skip

    def _planner(self, e: ct.PlannerStatus) -> list[Part]:
        tgt = e.target_pos_ecef_m
        flags = cv.PlannerFlags(0)
        if tgt is not None:
            flags |= cv.PlannerFlags.TARGET_VALID
        if e.keepout_active:
            flags |= cv.PlannerFlags.KEEPOUT_ACTIVE
        tx, ty, tz = (0.0, 0.0, 0.0) if tgt is None else (float(x) for x in tgt)
        vals = (e.t_gps_s, int(e.epoch_seq) & cv.U32_MAX, STRATEGIES.index(e.strategy), int(flags))
        vals += (tx, ty, tz, float(e.keepout_radius_m), float(e.predicted_pdop))
        return [self.lay.COOPNAV_PLANNER_STATUS.write(vals)]

    def _sim_status(self, e: SimStatus) -> list[Part]:
        vals = (e.t_gps_s, int(e.epoch_seq) & cv.U32_MAX, float(e.timeout_s))
        vals += (SIM_CLOCKS.index(e.clock), SIM_STATES.index(e.state))
        return [self.lay.COOPNAV_SIM_STATUS.write(vals)]
