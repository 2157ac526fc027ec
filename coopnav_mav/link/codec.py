"""MAVLink <-> coopnav dataclasses, with validation and counters.

Mapping (``t_gps_s`` is continuous GPS time; MAVLink ``time_usec`` fields carry UNIX time,
``t_unix = t_gps - leap + 315964800``; ``time_boot_ms`` fields are mapped through the
sender's SYSTEM_TIME):

===================  ==========================================================  ===========
event                MAVLink                                                     precision
===================  ==========================================================  ===========
ImuSample            HIL_SENSOR (accel m/s^2, gyro rad/s, body FRD); ``dt_s`` =   1 us, f32
                     time since the sender's previous sample (first: nominal)
GnssEpoch            COOPNAV_GNSS_EPOCH header + ``count`` x COOPNAV_GNSS_OBS     exact (f64)
StandaloneFix        GPS_RAW_INT (lat/lon 1e-7 deg, alt_ellipsoid mm, eph/epv =  ~1 cm
                     HDOP/VDOP x100, h_acc/v_acc mm, ground speed + course)
UwbRange             RANGING_BEACON (range mm; beacon = anchor lat/lon/alt       1 mm, ~1 cm
                     WGS-84; hacc/vacc/range_accuracy mm; NLOS -> SIGNAL_POOR)
VehicleState         GLOBAL_POSITION_INT (+ HEARTBEAT mode/armed, +              ~1 cm, 1 ms
                     POSITION_TARGET_GLOBAL_INT target)
Truth                COOPNAV_TRUTH                                               f64 / f32
UgvGoto              SET_POSITION_TARGET_GLOBAL_INT (position only)              ~1 cm
UgvHold, EpochAck    COOPNAV_EPOCH_ACK
NavSolution          COOPNAV_NAV_SOLUTION
PlannerStatus        COOPNAV_PLANNER_STATUS
SimStatus            COOPNAV_SIM_STATUS
===================  ==========================================================  ===========

Heights: MAVLink's ``alt`` fields are AMSL; with no geoid model here they carry the WGS-84
ellipsoidal height (``alt_ellipsoid`` and RANGING_BEACON's WGS84 alt_type are exact).

Decoding drops, and counts by reason in ``Codec.counters``: non-finite numbers
(``nonfinite``), values outside physical ranges (``out_of_range``), observations that do
not fit their epoch (``epoch_mismatch``) and epochs that never completed
(``incomplete_epoch``).  Frame-level rejections are counted by :mod:`framing`.

Hot messages are packed and unpacked with the dialect's own ``struct`` layouts
(``MAVLink_*_message.unpacker``) and C-level ``itemgetter`` permutations rather than through
pymavlink message objects, which is what keeps the codec at pymavlink's speed while it also
validates and builds dataclasses.  Everything else is decoded by pymavlink.
"""

from __future__ import annotations

import functools
import math
import struct
from collections import Counter
from collections.abc import Callable, Iterable
from operator import itemgetter
from types import ModuleType
from typing import Any

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core.gnss_time import leap_seconds_at_gps
from coopnav_mav.core.types import (
    GnssEpoch,
    ImuSample,
    StandaloneFix,
    Truth,
    UgvGoto,
    UgvHold,
    UwbRange,
    VehicleState,
)
from coopnav_mav.link import dialect as _dialect
from coopnav_mav.link.framing import Frame
from coopnav_mav.link.messages import (
    EPOCH_ACTIONS,
    SIM_CLOCKS,
    SIM_STATES,
    STRATEGIES,
    EpochAck,
    NavSolution,
    PlannerStatus,
    SimStatus,
)

GPS_UNIX_OFFSET_S = 315964800  # 1980-01-06 minus 1970-01-01
RECEIVERS = ("uav", "ugv")  # COOPNAV_RECEIVER
GNSS_LETTERS = "GREC"  # COOPNAV_GNSS_SYSTEM order
_GNSS_INDEX = {c: i for i, c in enumerate(GNSS_LETTERS)}
OBS_LOCK = 1
OBS_SLIP = 2

# ArduPilot Rover custom modes (Rover/mode.h)
ROVER_MODES = {"MANUAL": 0, "HOLD": 4, "GUIDED": 15}
ROVER_MODE_NAMES = {v: k for k, v in ROVER_MODES.items()}

# physical sanity ranges for decoded values
MAX_ACCEL_MPS2 = 2000.0  # ~200 g
MAX_GYRO_RPS = 100.0
MIN_PSEUDORANGE_M = 1.0e6
MAX_PSEUDORANGE_M = 1.0e8
MIN_SAT_RADIUS_M = 1.0e7  # LEO is out of scope; MEO ~2.66e7, GEO ~4.2e7
MAX_SAT_RADIUS_M = 5.0e7
MAX_SAT_SPEED_MPS = 1.0e4
MAX_SAT_CLOCK_M = 3.0e6  # 10 ms
MAX_DOPPLER_HZ = 1.0e5
MAX_CN0_DBHZ = 120.0
MIN_WAVELENGTH_M = 0.1
MAX_WAVELENGTH_M = 0.3
MAX_RANGE_M = 1.0e6  # UWB
MIN_ALT_M = -1.0e4
MAX_ALT_M = 1.0e5
MAX_VEHICLE_SPEED_MPS = 1.0e3
MAX_POS_RADIUS_M = 1.0e8  # an ECEF position must be inside this
MIN_POS_RADIUS_M = 6.0e6  # and outside this (Earth's surface is ~6.36e6 .. 6.38e6)
UWB_CARRIER_MHZ = 4300  # Time Domain P410 centre frequency
TYPE_MASK_POSITION_ONLY = 0b0000_1101_1111_1000  # ignore vel, accel, yaw, yaw rate
U16_MAX = 0xFFFF
U32_MAX = 0xFFFFFFFF
I32_MAX = 0x7FFFFFFF


@functools.lru_cache(maxsize=256)
def unix_us_from_gps(t_gps_s: float) -> int:
    """UNIX microseconds of a GPS time (leap seconds applied)."""
    return round((t_gps_s - leap_seconds_at_gps(int(t_gps_s)) + GPS_UNIX_OFFSET_S) * 1e6)


def gps_from_unix_us(t_unix_us: int) -> float:
    g = t_unix_us * 1e-6 - GPS_UNIX_OFFSET_S
    return g + leap_seconds_at_gps(int(g) + leap_seconds_at_gps(int(g)))


def sat_fields(sat_id: str) -> tuple[int, int]:
    """``"G05" -> (0, 5)`` (COOPNAV_GNSS_SYSTEM, satellite number)."""
    return _GNSS_INDEX[sat_id[0]], int(sat_id[1:])


def sat_name(gnss_id: int, sv_id: int) -> str:
    return f"{GNSS_LETTERS[gnss_id]}{sv_id:02d}"


def _finite(*vals: float) -> bool:
    # one C-level sum instead of one isfinite call per value: NaN and inf propagate
    return math.isfinite(sum(vals))


class Layout:
    """Wire layout of one message: flat struct positions of its (ordered) fields."""

    __slots__ = ("cls", "msgid", "crc_extra", "struct", "size", "pos", "pad", "_zeros")

    def __init__(self, cls: type):
        self.cls = cls
        self.msgid: int = cls.id
        self.crc_extra: int = cls.crc_extra
        self.struct: struct.Struct = cls.unpacker
        self.size: int = cls.unpacker.size
        self.pad = bytes(self.size)
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        self.pos: dict[str, list[int]] = {}
        self._zeros: list[Any] = []
        k = 0
        for name, alen in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
            if alen and types[name] == "char":
                self.pos[name] = [k]
                self._zeros.append(b"")
                k += 1
            else:
                n = alen or 1
                self.pos[name] = list(range(k, k + n))
                self._zeros.extend([0] * n)
                k += n

    def _flat(self, names: Iterable[str]) -> list[int]:
        return [p for n in names for p in self.pos[n]]

    def getter(self, *names: str) -> Callable[[tuple], tuple]:
        """``get(values) -> tuple`` of the named fields (arrays expanded) in that order."""
        idx = self._flat(names)
        g = itemgetter(*idx)
        return g if len(idx) > 1 else (lambda v: (g(v),))

    def packer(self, *names: str) -> Callable[[tuple], bytes]:
        """``pack(values) -> payload`` with ``values`` the named fields in that order (arrays
        expanded); fields not named are zero."""
        given = self._flat(names)
        nflat = len(self._zeros)
        where = {w: i for i, w in enumerate(given)}
        missing = [w for w in range(nflat) if w not in where]
        # a value tuple extended by the zeros of the fields not named
        perm = [where[w] if w in where else len(given) + missing.index(w) for w in range(nflat)]
        tail = tuple(self._zeros[w] for w in missing)
        reorder = itemgetter(*perm)
        pack = self.struct.pack
        return lambda vals: pack(*reorder(vals + tail))

    def unpack(self, payload: bytes) -> tuple:
        n = len(payload)
        if n < self.size:
            payload = payload + self.pad[n:]
        elif n > self.size:
            payload = payload[: self.size]
        return self.struct.unpack(payload)


class Codec:
    """Stateful encoder/decoder for one link.

    ``vehicles`` maps MAVLink system ids to vehicle names.  ``imu_dt_s`` is the nominal IMU
    interval used for the first sample of a stream.  ``boot_t_gps_s`` is the GPS time at
    which this side's ``time_boot_ms`` is zero (for the messages we encode that carry it).
    """

    def __init__(
        self,
        *,
        vehicles: dict[int, str] | None = None,
        imu_dt_s: float = 0.01,
        boot_t_gps_s: float = 0.0,
        counters: Counter | None = None,
        module: ModuleType | None = None,
    ):
        self.m = module if module is not None else _dialect.load()
        self.vehicles = dict(vehicles) if vehicles is not None else {1: "uav", 2: "ugv"}
        self.sysids = {v: k for k, v in self.vehicles.items()}
        self.imu_dt_s = float(imu_dt_s)
        self.boot_t_gps_s = float(boot_t_gps_s)
        self.home_h_m: float | None = None  # GLOBAL_POSITION_INT.relative_alt reference
        self.counters: Counter = Counter() if counters is None else counters
        self.crc_extra: dict[int, int] = {k: c.crc_extra for k, c in self.m.mavlink_map.items()}
        self._mav = self.m.MAVLink(None)  # generic decoding (no key: framing checked it)
        self._mav.robust_parsing = True
        self._pmav = self.m.MAVLink(None)  # generic encoding (payload extraction)
        m = self.m
        L = self.layout
        # --- per-message getters/packers ---------------------------------------------
        self._hs = L(m.MAVLINK_MSG_ID_HIL_SENSOR)
        hs_names = ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro")
        self._hs_get = self._hs.getter(*hs_names)
        self._hs_pack = self._hs.packer(*hs_names, "fields_updated")
        self._ep = L(m.MAVLINK_MSG_ID_COOPNAV_GNSS_EPOCH)
        ep_names = ("t_gps", "seq", "receiver", "count")
        self._ep_get = self._ep.getter(*ep_names)
        self._ep_pack = self._ep.packer(*ep_names)
        self._ob = L(m.MAVLINK_MSG_ID_COOPNAV_GNSS_OBS)
        ob_names = (
            "t_gps",
            "seq",
            "receiver",
            "index",
            "count",
            "gnss_id",
            "sv_id",
            "flags",
            "pseudorange",
            "carrier_phase",
            "doppler",
            "cn0",
            "wavelength",
            "sat_x",
            "sat_y",
            "sat_z",
            "sat_vx",
            "sat_vy",
            "sat_vz",
            "sat_clock",
        )
        self._ob_get = self._ob.getter(*ob_names)
        self._ob_pack = self._ob.packer(*ob_names)
        self._gr = L(m.MAVLINK_MSG_ID_GPS_RAW_INT)
        gr_names = (
            "time_usec",
            "fix_type",
            "lat",
            "lon",
            "alt",
            "eph",
            "epv",
            "vel",
            "cog",
            "satellites_visible",
            "alt_ellipsoid",
            "h_acc",
            "v_acc",
            "vel_acc",
        )
        self._gr_get = self._gr.getter(*gr_names)
        self._gr_pack = self._gr.packer(*gr_names)
        self._rb = L(m.MAVLINK_MSG_ID_RANGING_BEACON)
        rb_names = (
            "time_usec",
            "beacon_id",
            "range",
            "lat",
            "lon",
            "alt",
            "alt_type",
            "hacc_est",
            "vacc_est",
            "carrier_freq",
            "range_accuracy",
            "sequence",
            "status",
        )
        self._rb_get = self._rb.getter(*rb_names)
        self._rb_pack = self._rb.packer(*rb_names)
        self._rb_seq = 0
        self._gp = L(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
        gp_names = ("time_boot_ms", "lat", "lon", "alt", "relative_alt", "vx", "vy", "vz", "hdg")
        self._gp_get = self._gp.getter(*gp_names)
        self._gp_pack = self._gp.packer(*gp_names)
        self._pt = L(m.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT)
        pt_names = ("time_boot_ms", "coordinate_frame", "type_mask", "lat_int", "lon_int", "alt")
        self._pt_get = self._pt.getter(*pt_names)
        self._pt_pack = self._pt.packer(*pt_names)
        self._sp = L(m.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT)
        sp_names = (
            "time_boot_ms",
            "target_system",
            "target_component",
            "coordinate_frame",
            "type_mask",
            "lat_int",
            "lon_int",
            "alt",
        )
        self._sp_pack = self._sp.packer(*sp_names)
        self._tr = L(m.MAVLINK_MSG_ID_COOPNAV_TRUTH)
        tr_names = ("t_gps", "vehicle", "x", "y", "z", "vx", "vy", "vz", "q")
        tr_names += ("clock_bias", "clock_drift")
        self._tr_get = self._tr.getter(*tr_names)
        self._tr_pack = self._tr.packer(*tr_names)
        self._ns = L(m.MAVLINK_MSG_ID_COOPNAV_NAV_SOLUTION)
        ns_names = ("t_gps", "epoch_seq", "x", "y", "z", "vx", "vy", "vz", "covariance")
        ns_names += ("clock_bias", "pdop_gnss", "pdop_aug", "uwb_residual", "uwb_test_ratio")
        ns_names += ("sats_used", "sats_gated", "health")
        self._ns_get = self._ns.getter(*ns_names)
        self._ns_pack = self._ns.packer(*ns_names)
        self._ps = L(m.MAVLINK_MSG_ID_COOPNAV_PLANNER_STATUS)
        ps_names = ("t_gps", "epoch_seq", "strategy", "flags", "target_x", "target_y")
        ps_names += ("target_z", "keepout_radius", "predicted_pdop")
        self._ps_get = self._ps.getter(*ps_names)
        self._ps_pack = self._ps.packer(*ps_names)
        self._ea = L(m.MAVLINK_MSG_ID_COOPNAV_EPOCH_ACK)
        ea_names = ("t_gps", "epoch_seq", "target_system", "target_component", "action")
        self._ea_get = self._ea.getter(*ea_names)
        self._ea_pack = self._ea.packer(*ea_names)
        self._ss = L(m.MAVLINK_MSG_ID_COOPNAV_SIM_STATUS)
        ss_names = ("t_gps", "epoch_seq", "timeout", "clock", "state")
        self._ss_get = self._ss.getter(*ss_names)
        self._ss_pack = self._ss.packer(*ss_names)
        self._st = L(m.MAVLINK_MSG_ID_SYSTEM_TIME)
        self._hb_id = m.MAVLINK_MSG_ID_HEARTBEAT
        # --- receive state -------------------------------------------------------------
        self._imu_last: dict[int, float] = {}
        self._epochs: dict[tuple[int, int], list] = {}  # (sysid, receiver) -> assembly
        self._boot_offset: dict[int, float] = {}  # sysid -> t_gps of time_boot_ms 0
        self._mode: dict[int, tuple[str, bool]] = {}  # sysid -> (mode, armed)
        self._target: dict[int, np.ndarray] = {}
        self._dec: dict[int, Callable[[Frame], list]] = {
            self._hs.msgid: self._dec_hil_sensor,
            self._ep.msgid: self._dec_epoch,
            self._ob.msgid: self._dec_obs,
            self._gr.msgid: self._dec_gps_raw,
            self._rb.msgid: self._dec_ranging,
            self._gp.msgid: self._dec_global_pos,
            self._pt.msgid: self._dec_pos_target,
            self._tr.msgid: self._dec_truth,
            self._ns.msgid: self._dec_nav,
            self._ps.msgid: self._dec_planner,
            self._ea.msgid: self._dec_ack,
            self._ss.msgid: self._dec_sim_status,
            self._st.msgid: self._dec_system_time,
            self._hb_id: self._dec_heartbeat,
        }
        self._enc: dict[type, Callable[[Any], list[tuple[int, int, bytes]]]] = {
            ImuSample: self._enc_imu,
            GnssEpoch: self._enc_epoch,
            StandaloneFix: self._enc_fix,
            UwbRange: self._enc_uwb,
            VehicleState: self._enc_vehicle,
            Truth: self._enc_truth,
            UgvGoto: self._enc_goto,
            UgvHold: self._enc_hold,
            NavSolution: self._enc_nav,
            PlannerStatus: self._enc_planner,
            EpochAck: self._enc_ack,
            SimStatus: self._enc_sim_status,
        }

    # ------------------------------------------------------------------ public API
    @functools.cache  # noqa: B019 - one Codec per link, few layouts
    def layout(self, msgid: int) -> Layout:
        return Layout(self.m.mavlink_map[msgid])

    def decode(self, frame: Frame) -> list:
        """Events/messages carried by one frame: core dataclasses, link dataclasses, or a
        pymavlink message object for anything else (an empty list if it was dropped or
        only updated state, e.g. the first obs of an epoch)."""
        h = self._dec.get(frame.msgid)
        if h is not None:
            return h(frame)
        msg = self.message(frame)
        return [] if msg is None else [msg]

    def message(self, frame: Frame):
        """The frame as a pymavlink message object (``None`` and counted if it will not
        decode)."""
        try:
            return self._mav.decode(bytearray(frame.raw))
        except Exception:  # pymavlink raises MAVError or struct.error on odd payloads
            self.counters["bad_payload"] += 1
            return None

    def encode(self, item: Any) -> list[tuple[int, int, bytes]]:
        """``[(msgid, crc_extra, payload), ...]`` for one event, command or link message."""
        return self._enc[type(item)](item)

    def encode_message(self, msg) -> tuple[int, int, bytes]:
        """Payload of a pymavlink message object (any message of the dialect)."""
        buf = msg.pack(self._pmav)
        return msg.get_msgId(), msg.crc_extra, bytes(buf[10 : 10 + buf[1]])

    def vehicle(self, sysid: int) -> str:
        return self.vehicles.get(sysid, f"sys{sysid}")

    def boot_ms(self, t_gps_s: float) -> int:
        return max(0, round((t_gps_s - self.boot_t_gps_s) * 1000.0)) & U32_MAX

    def t_from_boot_ms(self, sysid: int, time_boot_ms: int) -> float | None:
        off = self._boot_offset.get(sysid)
        return None if off is None else off + time_boot_ms * 1e-3

    def reset(self) -> None:
        """Forget receive state (e.g. after a reconnect)."""
        self._imu_last.clear()
        self._epochs.clear()
        self._boot_offset.clear()
        self._mode.clear()
        self._target.clear()

    def _bad(self, reason: str) -> list:
        self.counters[reason] += 1
        return []

    _skip = _bad  # an event we cannot encode (e.g. no position yet): counted, not sent

    # ------------------------------------------------------------------ IMU
    def _enc_imu(self, e: ImuSample):
        f = e.f_b_mps2
        w = e.w_ib_b_rps
        vals = (unix_us_from_gps(e.t_gps_s), float(f[0]), float(f[1]), float(f[2]))
        vals += (float(w[0]), float(w[1]), float(w[2]), 0x3F)  # fields_updated: accel+gyro
        return [(self._hs.msgid, self._hs.crc_extra, self._hs_pack(vals))]

    def _dec_hil_sensor(self, fr: Frame):
        t_us, ax, ay, az, gx, gy, gz = self._hs_get(self._hs.unpack(fr.payload))
        if not _finite(ax, ay, az, gx, gy, gz):
            return self._bad("nonfinite")
        if (
            max(abs(ax), abs(ay), abs(az)) > MAX_ACCEL_MPS2
            or max(abs(gx), abs(gy), abs(gz)) > MAX_GYRO_RPS
            or t_us == 0
        ):
            return self._bad("out_of_range")
        t = gps_from_unix_us(t_us)
        last = self._imu_last.get(fr.sysid)
        dt = t - last if last is not None and 0.0 < t - last < 1.0 else self.imu_dt_s
        if last is not None and t <= last:
            return self._bad("out_of_range")  # time going backwards: a stale or replayed frame
        self._imu_last[fr.sysid] = t
        return [
            ImuSample(t, dt, np.array((ax, ay, az)), np.array((gx, gy, gz)), self.vehicle(fr.sysid))
        ]

    # ------------------------------------------------------------------ raw GNSS
    def _enc_epoch(self, e: GnssEpoch):
        rx = RECEIVERS.index(e.receiver)
        n = e.n
        if n > 255:
            raise ValueError("a GNSS epoch holds at most 255 observations")
        seq = int(e.seq) & U32_MAX
        out = [(self._ep.msgid, self._ep.crc_extra, self._ep_pack((e.t_gps_s, seq, rx, n)))]
        if n == 0:
            return out
        flags = np.where(e.lock, OBS_LOCK, 0) | np.where(e.slip, OBS_SLIP, 0)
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
        pack = self._ob_pack
        mid, crc = self._ob.msgid, self._ob.crc_extra
        head = (e.t_gps_s, seq, rx)
        for i, (sat, fl, row) in enumerate(zip(e.sat_ids, flags.tolist(), cols, strict=True)):
            g, sv = sat_fields(sat)
            out.append((mid, crc, pack(head + (i, n, g, sv, fl, *row))))
        return out

    def _dec_epoch(self, fr: Frame):
        t, seq, rx, count = self._ep_get(self._ep.unpack(fr.payload))
        if not math.isfinite(t):
            return self._bad("nonfinite")
        if rx >= len(RECEIVERS) or t <= 0.0:
            return self._bad("out_of_range")
        key = (fr.sysid, rx)
        prev = self._epochs.get(key)
        if prev is not None:
            self.counters["incomplete_epoch"] += 1
        asm = [t, seq, count, set(), []]  # t, seq, count, indices seen, valid rows
        self._epochs[key] = asm
        return self._finish_epoch(fr.sysid, rx, asm) if count == 0 else []

    def _dec_obs(self, fr: Frame):
        v = self._ob_get(self._ob.unpack(fr.payload))
        t, seq, rx, idx, count, g, sv, fl = v[:8]
        key = (fr.sysid, rx)
        asm = self._epochs.get(key)
        if asm is None or asm[1] != seq or asm[2] != count or idx >= count or idx in asm[3]:
            return self._bad("epoch_mismatch")
        asm[3].add(idx)
        nums = v[8:]
        if not _finite(t, *nums):
            self.counters["nonfinite"] += 1
        elif not self._obs_ok(g, sv, nums):
            self.counters["out_of_range"] += 1
        else:
            asm[4].append((idx, sat_name(g, sv), fl, nums))
        if len(asm[3]) == count:
            return self._finish_epoch(fr.sysid, rx, asm)
        return []

    @staticmethod
    def _obs_ok(g: int, sv: int, nums: tuple) -> bool:
        pr, _cp, dop, cn0, lam, x, y, z, vx, vy, vz, clk = nums
        r2 = x * x + y * y + z * z
        return (
            g < len(GNSS_LETTERS)
            and 1 <= sv <= 99
            and MIN_PSEUDORANGE_M < pr < MAX_PSEUDORANGE_M
            and abs(dop) < MAX_DOPPLER_HZ
            and 0.0 <= cn0 < MAX_CN0_DBHZ
            and MIN_WAVELENGTH_M < lam < MAX_WAVELENGTH_M
            and MIN_SAT_RADIUS_M**2 < r2 < MAX_SAT_RADIUS_M**2
            and vx * vx + vy * vy + vz * vz < MAX_SAT_SPEED_MPS**2
            and abs(clk) < MAX_SAT_CLOCK_M
        )

    def _finish_epoch(self, sysid: int, rx: int, asm: list):
        del self._epochs[(sysid, rx)]
        rows = sorted(asm[4], key=lambda r: r[0])
        if rows:
            a = np.array([r[3] for r in rows], dtype=float)
            fl = np.array([r[2] for r in rows], dtype=np.uint8)
        else:
            a = np.zeros((0, 12))
            fl = np.zeros(0, dtype=np.uint8)
        return [
            GnssEpoch(
                t_gps_s=asm[0],
                receiver=RECEIVERS[rx],
                seq=asm[1],
                sat_ids=tuple(r[1] for r in rows),
                pseudorange_m=a[:, 0].copy(),
                carrier_cycles=a[:, 1].copy(),
                doppler_hz=a[:, 2].copy(),
                cn0_dbhz=a[:, 3].copy(),
                wavelength_m=a[:, 4].copy(),
                lock=(fl & OBS_LOCK) != 0,
                slip=(fl & OBS_SLIP) != 0,
                sat_pos_ecef_m=a[:, 5:8].copy(),
                sat_vel_ecef_mps=a[:, 8:11].copy(),
                sat_clock_m=a[:, 11].copy(),
            )
        ]

    # ------------------------------------------------------------------ GPS_RAW_INT
    def _enc_fix(self, e: StandaloneFix):
        fix_type = int(e.fix_type)
        if np.all(np.isfinite(e.pos_ecef_m)):
            lat, lon, h = frames.ecef2lla(e.pos_ecef_m)
            lat_d, lon_d, h = math.degrees(float(lat)), math.degrees(float(lon)), float(h)
            v = e.vel_ecef_mps if np.all(np.isfinite(e.vel_ecef_mps)) else np.zeros(3)
            ve, vn, _vu = (v @ frames.R_enu2ecef(float(lat), float(lon))).tolist()
        else:  # no position: zeros, as ArduPilot sends before its first fix
            lat_d = lon_d = h = ve = vn = 0.0
            fix_type = min(fix_type, 1)
        speed = math.hypot(ve, vn)
        cog = (
            round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100) % 36000
            if speed > 0.1
            else U16_MAX
        )
        vals = (
            unix_us_from_gps(e.t_gps_s),
            fix_type,
            round(lat_d * 1e7),
            round(lon_d * 1e7),
            round(h * 1000),
            _u16(e.hdop * 100),
            _u16(e.vdop * 100),
            _u16(speed * 100),
            cog,
            min(e.num_sats, 254),
            round(h * 1000),
            _u32(e.hacc_m * 1000),
            _u32(e.vacc_m * 1000),
            0,
        )
        return [(self._gr.msgid, self._gr.crc_extra, self._gr_pack(vals))]

    def _dec_gps_raw(self, fr: Frame):
        v = self._gr_get(self._gr.unpack(fr.payload))
        t_us, fix, lat, lon, alt, eph, epv, vel, cog, nsat, alt_e, hacc, vacc, _va = v
        if abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000 or fix > 8 or t_us == 0:
            return self._bad("out_of_range")
        h = (alt_e if alt_e != 0 else alt) * 1e-3
        if not MIN_ALT_M < h < MAX_ALT_M:
            return self._bad("out_of_range")
        lat_r, lon_r = math.radians(lat * 1e-7), math.radians(lon * 1e-7)
        if fix < 2 and lat == 0 and lon == 0:  # no fix: no position
            pos = np.full(3, np.nan)
        else:
            pos = frames.lla2ecef(lat_r, lon_r, h)
        if vel != U16_MAX and cog != U16_MAX:
            c = math.radians(cog * 0.01)
            v_enu = (vel * 0.01 * math.sin(c), vel * 0.01 * math.cos(c), 0.0)
        else:
            v_enu = (0.0, 0.0, 0.0)
        vel_ecef = frames.R_enu2ecef(lat_r, lon_r) @ np.array(v_enu)
        hd = eph * 0.01 if eph != U16_MAX else math.nan
        vd = epv * 0.01 if epv != U16_MAX else math.nan
        return [
            StandaloneFix(
                t_gps_s=gps_from_unix_us(t_us),
                receiver=self.vehicle(fr.sysid),
                fix_type=int(fix),
                pos_ecef_m=pos,
                vel_ecef_mps=vel_ecef,
                clock_bias_m=math.nan,  # GPS_RAW_INT does not carry it
                pdop=math.hypot(hd, vd),
                hdop=hd,
                vdop=vd,
                hacc_m=hacc * 1e-3 if hacc != U32_MAX else math.nan,
                vacc_m=vacc * 1e-3 if vacc != U32_MAX else math.nan,
                num_sats=int(nsat) if nsat != 255 else 0,
            )
        ]

    # ------------------------------------------------------------------ RANGING_BEACON
    def _enc_uwb(self, e: UwbRange):
        if not np.all(np.isfinite(e.anchor_pos_ecef_m)) or not math.isfinite(e.range_m):
            return self._skip("tx_invalid")
        lat, lon, h = frames.ecef2lla(e.anchor_pos_ecef_m)
        self._rb_seq = (self._rb_seq + 1) & 0xFF
        vals = (
            unix_us_from_gps(e.t_gps_s),
            int(e.anchor_id) & U16_MAX,
            _u32(e.range_m * 1000),
            round(math.degrees(float(lat)) * 1e7),
            round(math.degrees(float(lon)) * 1e7),
            float(h),
            0,  # RANGING_BEACON_ALT_TYPE_WGS84
            _u32(e.anchor_hacc_m * 1000),
            _u32(e.anchor_vacc_m * 1000),
            UWB_CARRIER_MHZ,
            _u32(e.range_sigma_m * 1000),
            self._rb_seq,
            1 if e.los is False else 0,  # RANGING_BEACON_STATUS_FLAG_STATION_SIGNAL_POOR
        )
        return [(self._rb.msgid, self._rb.crc_extra, self._rb_pack(vals))]

    def _dec_ranging(self, fr: Frame):
        v = self._rb_get(self._rb.unpack(fr.payload))
        t_us, bid, rng, lat, lon, alt, alt_type, hacc, vacc, _f, racc, _seq, status = v
        if not math.isfinite(alt):
            return self._bad("nonfinite")
        if (
            rng == U32_MAX
            or rng > MAX_RANGE_M * 1000
            or lat == I32_MAX
            or lon == I32_MAX
            or abs(lat) > 900_000_000
            or abs(lon) > 1_800_000_000
            or not MIN_ALT_M < alt < MAX_ALT_M
            or alt_type != 0  # an MSL beacon altitude would need a geoid model
            or t_us == 0
        ):
            return self._bad("out_of_range")
        anchor = frames.lla2ecef(math.radians(lat * 1e-7), math.radians(lon * 1e-7), alt)
        return [
            UwbRange(
                t_gps_s=gps_from_unix_us(t_us),
                range_m=rng * 1e-3,
                range_sigma_m=racc * 1e-3 if racc != U32_MAX else math.nan,
                anchor_pos_ecef_m=anchor,
                anchor_hacc_m=hacc * 1e-3 if hacc != U32_MAX else math.nan,
                anchor_vacc_m=vacc * 1e-3 if vacc != U32_MAX else math.nan,
                anchor_id=int(bid),
                los=False if status & 1 else None,
            )
        ]

    # ------------------------------------------------------------------ vehicle state
    def _enc_vehicle(self, e: VehicleState):
        if not np.all(np.isfinite(e.pos_ecef_m)):
            return self._skip("tx_invalid")  # no fix yet: nothing to report
        lat, lon, h = frames.ecef2lla(e.pos_ecef_m)
        lat, lon, h = float(lat), float(lon), float(h)
        v = np.asarray(e.vel_ecef_mps) if np.all(np.isfinite(e.vel_ecef_mps)) else np.zeros(3)
        vn, ve, vd = (frames.R_ned2ecef(lat, lon).T @ v).tolist()
        speed = math.hypot(vn, ve)
        hdg = (
            round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100) % 36000
            if speed > 0.1
            else U16_MAX
        )
        boot = self.boot_ms(e.t_gps_s)
        vals = (
            boot,
            round(math.degrees(lat) * 1e7),
            round(math.degrees(lon) * 1e7),
            round(h * 1000),
            round((h - (self.home_h_m or 0.0)) * 1000),
            _i16(vn * 100),
            _i16(ve * 100),
            _i16(vd * 100),
            hdg,
        )
        out = [(self._gp.msgid, self._gp.crc_extra, self._gp_pack(vals))]
        if e.target_pos_ecef_m is not None and np.all(np.isfinite(e.target_pos_ecef_m)):
            tl, tn, th = frames.ecef2lla(e.target_pos_ecef_m)
            tv = (boot, 5, TYPE_MASK_POSITION_ONLY, round(math.degrees(float(tl)) * 1e7))
            tv += (round(math.degrees(float(tn)) * 1e7), float(th))
            out.append((self._pt.msgid, self._pt.crc_extra, self._pt_pack(tv)))
        return out

    def _dec_global_pos(self, fr: Frame):
        boot, lat, lon, alt, _rel, vx, vy, vz, _hdg = self._gp_get(self._gp.unpack(fr.payload))
        if (
            abs(lat) > 900_000_000
            or abs(lon) > 1_800_000_000
            or not MIN_ALT_M < alt * 1e-3 < MAX_ALT_M
        ):
            return self._bad("out_of_range")
        t = self.t_from_boot_ms(fr.sysid, boot)
        if t is None:
            return self._bad("no_time_ref")  # SYSTEM_TIME not seen yet from this system
        lat_r, lon_r = math.radians(lat * 1e-7), math.radians(lon * 1e-7)
        pos = frames.lla2ecef(lat_r, lon_r, alt * 1e-3)
        vel = frames.R_ned2ecef(lat_r, lon_r) @ np.array((vx * 0.01, vy * 0.01, vz * 0.01))
        mode, armed = self._mode.get(fr.sysid, ("HOLD", False))
        return [
            VehicleState(
                t_gps_s=t,
                vehicle=self.vehicle(fr.sysid),
                pos_ecef_m=pos,
                vel_ecef_mps=vel,
                mode=mode,
                armed=armed,
                target_pos_ecef_m=self._target.get(fr.sysid),
            )
        ]

    def _dec_pos_target(self, fr: Frame):
        _boot, frame_id, _mask, lat, lon, alt = self._pt_get(self._pt.unpack(fr.payload))
        if not math.isfinite(alt):
            return self._bad("nonfinite")
        if abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000 or not MIN_ALT_M < alt < MAX_ALT_M:
            return self._bad("out_of_range")
        self._target[fr.sysid] = frames.lla2ecef(
            math.radians(lat * 1e-7), math.radians(lon * 1e-7), alt
        )
        return []

    def _dec_heartbeat(self, fr: Frame):
        msg = self.message(fr)
        if msg is None:
            return []
        if (
            msg.autopilot == self.m.MAV_AUTOPILOT_ARDUPILOTMEGA
            and msg.type == self.m.MAV_TYPE_GROUND_ROVER
        ):
            name = ROVER_MODE_NAMES.get(msg.custom_mode, f"MODE{msg.custom_mode}")
            self._mode[fr.sysid] = (name, bool(msg.base_mode & self.m.MAV_MODE_FLAG_SAFETY_ARMED))
        return [msg]

    def _dec_system_time(self, fr: Frame):
        msg = self.message(fr)
        if msg is None:
            return []
        if msg.time_unix_usec > 0:
            self._boot_offset[fr.sysid] = (
                gps_from_unix_us(msg.time_unix_usec) - msg.time_boot_ms * 1e-3
            )
        return [msg]

    # ------------------------------------------------------------------ truth
    def _enc_truth(self, e: Truth):
        p = e.pos_ecef_m
        v = e.vel_ecef_mps
        q = e.q_b2e_wxyz
        vals = (e.t_gps_s, RECEIVERS.index(e.vehicle), float(p[0]), float(p[1]), float(p[2]))
        vals += (float(v[0]), float(v[1]), float(v[2]), float(q[0]), float(q[1]))
        vals += (float(q[2]), float(q[3]), float(e.clock_bias_m), float(e.clock_drift_mps))
        return [(self._tr.msgid, self._tr.crc_extra, self._tr_pack(vals))]

    def _dec_truth(self, fr: Frame):
        v = self._tr_get(self._tr.unpack(fr.payload))
        if not _finite(v[0], *v[2:]):
            return self._bad("nonfinite")
        if v[1] >= len(RECEIVERS):
            return self._bad("out_of_range")
        return [
            Truth(
                t_gps_s=v[0],
                vehicle=RECEIVERS[v[1]],
                pos_ecef_m=np.array(v[2:5]),
                vel_ecef_mps=np.array(v[5:8]),
                q_b2e_wxyz=np.array(v[8:12]),
                clock_bias_m=v[12],
                clock_drift_mps=v[13],
            )
        ]

    # ------------------------------------------------------------------ commands
    def _enc_goto(self, e: UgvGoto):
        if not np.all(np.isfinite(e.target_pos_ecef_m)):
            raise ValueError(f"UgvGoto target is not finite: {e.target_pos_ecef_m}")
        lat, lon, h = frames.ecef2lla(e.target_pos_ecef_m)
        vals = (
            self.boot_ms(e.t_gps_s),
            self.sysids.get("ugv", 2),
            1,
            5,  # MAV_FRAME_GLOBAL_INT: alt is absolute (here: ellipsoidal, see module doc)
            TYPE_MASK_POSITION_ONLY,
            round(math.degrees(float(lat)) * 1e7),
            round(math.degrees(float(lon)) * 1e7),
            float(h),
        )
        return [(self._sp.msgid, self._sp.crc_extra, self._sp_pack(vals))]

    def _enc_hold(self, e: UgvHold):
        return self._enc_ack(EpochAck(e.t_gps_s, e.epoch_seq, "hold", self.sysids.get("ugv", 2)))

    def _enc_ack(self, e: EpochAck):
        vals = (e.t_gps_s, int(e.epoch_seq) & U32_MAX, e.target_system, e.target_component)
        vals += (EPOCH_ACTIONS.index(e.action),)
        return [(self._ea.msgid, self._ea.crc_extra, self._ea_pack(vals))]

    def _dec_ack(self, fr: Frame):
        t, seq, ts, tc, action = self._ea_get(self._ea.unpack(fr.payload))
        if not math.isfinite(t):
            return self._bad("nonfinite")
        if action >= len(EPOCH_ACTIONS):
            return self._bad("out_of_range")
        return [EpochAck(t, seq, EPOCH_ACTIONS[action], ts, tc)]

    # ------------------------------------------------------------------ companion outputs
    def _enc_nav(self, e: NavSolution):
        p = e.pos_ecef_m
        v = e.vel_ecef_mps
        c = np.asarray(e.cov_pos_enu_m2)
        vals = (e.t_gps_s, int(e.epoch_seq) & U32_MAX, float(p[0]), float(p[1]), float(p[2]))
        vals += (float(v[0]), float(v[1]), float(v[2]))
        vals += tuple(c[np.triu_indices(3)].tolist())
        vals += (float(e.clock_bias_m), e.pdop_gnss, e.pdop_aug, e.uwb_residual_m)
        vals += (e.uwb_test_ratio, min(e.sats_used, 255), min(e.sats_gated, 255), e.health & 0xFF)
        return [(self._ns.msgid, self._ns.crc_extra, self._ns_pack(vals))]

    def _dec_nav(self, fr: Frame):
        v = self._ns_get(self._ns.unpack(fr.payload))
        if not _finite(*v[0:1], *v[2:15]):  # pdop/uwb fields may be NaN ("invalid")
            return self._bad("nonfinite")
        if not MIN_POS_RADIUS_M**2 < v[2] ** 2 + v[3] ** 2 + v[4] ** 2 < MAX_POS_RADIUS_M**2:
            return self._bad("out_of_range")
        ee, en, eu, nn, nu, uu = v[8:14]
        cov = np.array(((ee, en, eu), (en, nn, nu), (eu, nu, uu)))
        if min(ee, nn, uu) < 0.0:
            return self._bad("out_of_range")
        return [
            NavSolution(
                t_gps_s=v[0],
                epoch_seq=v[1],
                pos_ecef_m=np.array(v[2:5]),
                vel_ecef_mps=np.array(v[5:8]),
                cov_pos_enu_m2=cov,
                clock_bias_m=v[14],
                pdop_gnss=v[15],
                pdop_aug=v[16],
                uwb_residual_m=v[17],
                uwb_test_ratio=v[18],
                sats_used=v[19],
                sats_gated=v[20],
                health=v[21],
            )
        ]

    def _enc_planner(self, e: PlannerStatus):
        tgt = e.target_pos_ecef_m
        flags = (1 if tgt is not None else 0) | (2 if e.keepout_active else 0)
        tx, ty, tz = (
            (0.0, 0.0, 0.0) if tgt is None else (float(tgt[0]), float(tgt[1]), float(tgt[2]))
        )
        vals = (e.t_gps_s, int(e.epoch_seq) & U32_MAX, STRATEGIES.index(e.strategy), flags)
        vals += (tx, ty, tz, float(e.keepout_radius_m), float(e.predicted_pdop))
        return [(self._ps.msgid, self._ps.crc_extra, self._ps_pack(vals))]

    def _dec_planner(self, fr: Frame):
        t, seq, strat, flags, tx, ty, tz, ko, pd = self._ps_get(self._ps.unpack(fr.payload))
        if not _finite(t, tx, ty, tz, ko):
            return self._bad("nonfinite")
        if strat >= len(STRATEGIES) or ko < 0.0:
            return self._bad("out_of_range")
        tgt = np.array((tx, ty, tz)) if flags & 1 else None
        return [PlannerStatus(t, seq, STRATEGIES[strat], tgt, ko, pd, bool(flags & 2))]

    def _enc_sim_status(self, e: SimStatus):
        vals = (e.t_gps_s, int(e.epoch_seq) & U32_MAX, float(e.timeout_s))
        vals += (SIM_CLOCKS.index(e.clock), SIM_STATES.index(e.state))
        return [(self._ss.msgid, self._ss.crc_extra, self._ss_pack(vals))]

    def _dec_sim_status(self, fr: Frame):
        t, seq, timeout, clock, state = self._ss_get(self._ss.unpack(fr.payload))
        if not _finite(t, timeout):
            return self._bad("nonfinite")
        if clock >= len(SIM_CLOCKS) or state >= len(SIM_STATES):
            return self._bad("out_of_range")
        return [SimStatus(t, seq, SIM_CLOCKS[clock], SIM_STATES[state], timeout)]


def _u16(x: float) -> int:
    return U16_MAX if not math.isfinite(x) else min(max(round(x), 0), U16_MAX - 1)


def _u32(x: float) -> int:
    return U32_MAX if not math.isfinite(x) else min(max(round(x), 0), U32_MAX - 1)


def _i16(x: float) -> int:
    return min(max(round(x), -32767), 32767) if math.isfinite(x) else 0
