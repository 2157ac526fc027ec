"""Stateless conversions between MAVLink field values and the core's units, and the checks a
decoded value must pass: each written once, used by every message that carries it.

Wire units are the dialect's (``units=`` in the XML; :mod:`~coopnav_mav.link.layouts`
checks them): scaled integers by :data:`SCALE` (lat/lon ``degE7``, ``mm``, ``cm/s``,
``cdeg``, ``us``, ``ms``), SI otherwise.  Integer fields use their type's maximum for
"unknown" (UINT16_MAX, UINT32_MAX; INT32_MAX for lat/lon).  Heights: MAVLink's ``alt``
fields are AMSL, but with no geoid model here they carry the WGS-84 ellipsoidal height.
``time_usec`` fields carry UNIX time (UTC: GPS time less the leap seconds).
"""

from __future__ import annotations

import enum
import math

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core.enums import SYSTEMS, UGV_MODE_NAMES
from coopnav_mav.core.gnss_time import GPS_EPOCH_UNIX_S, leap_seconds_at_gps

SCALE = {"us": 1e-6, "ms": 1e-3, "degE7": 1e-7, "mm": 1e-3, "mm/s": 1e-3, "cm/s": 1e-2,
         "cdeg": 1e-2}  # fmt: skip
"""SI value per integer step of each scaled wire unit."""
MM = SCALE["mm"]
CM = SCALE["cm/s"]
CDEG = SCALE["cdeg"]
E7 = SCALE["degE7"]

U8_MAX = 0xFF
U16_MAX = 0xFFFF
U32_MAX = 0xFFFFFFFF
I32_MAX = 0x7FFFFFFF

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
MIN_POS_RADIUS_M = 6.0e6  # an ECEF position must be outside this (Earth's surface ~6.36e6)
MAX_POS_RADIUS_M = 1.0e8  # and inside this
MIN_COURSE_SPEED_MPS = 0.1  # below it a course or heading is "unknown"
ANGLE_TOL_RAD = 1e-6  # float32 rounding of +-pi, +-pi/2 on the wire
MAX_ATTITUDE_RATE_GAP_S = 2.0  # ATTITUDE rates from reports at most this far apart

# common.xml / development.xml values the codec writes or tests
MAV_FRAME_GLOBAL_INT = 5  # alt absolute (here: ellipsoidal, see the module doc)
MAV_MODE_FLAG_SAFETY_ARMED = 128
TYPE_MASK_POSITION_ONLY = 0b0000_1101_1111_1000  # ignore vel, accel, yaw, yaw rate
RANGING_BEACON_ALT_TYPE_WGS84 = 0
RANGING_BEACON_STATUS_SIGNAL_POOR = 1
SIGNAL_POOR_DB = 6.0
"""RANGING_BEACON's SIGNAL_POOR is sent when the radio's total power exceeds its first
path's by more than this (Decawave's APS006: above 6 dB the direct path is likely blocked)."""
HIL_SENSOR_ACCEL_GYRO = 0x3F  # fields_updated: x/y/z accel and gyro
UWB_CARRIER_MHZ = 4300  # Time Domain P410 centre frequency


class ObsFlags(enum.IntFlag):
    """COOPNAV_OBS_FLAGS: tracking state of one observation (``GnssEpoch.lock``/``slip``)."""

    LOCK = 1
    SLIP = 2


class PlannerFlags(enum.IntFlag):
    """COOPNAV_PLANNER_FLAGS (``PlannerStatus.target_pos_ecef_m``/``keepout_active``)."""

    TARGET_VALID = 1
    KEEPOUT_ACTIVE = 2


# ------------------------------------------------------------------ time
def unix_us_from_gps(t_gps_s: float) -> int:
    """UNIX microseconds (a ``time_usec`` field) of a GPS time: ``t_gps - leap + epoch``."""
    return round((t_gps_s - leap_seconds_at_gps(t_gps_s) + GPS_EPOCH_UNIX_S) * 1e6)


def gps_from_unix_us(t_unix_us: int) -> float:
    """GPS time of a ``time_usec`` field (the leap count is looked up at the GPS instant,
    at most 18 s past the UTC one: one correction step)."""
    g = t_unix_us * 1e-6 - GPS_EPOCH_UNIX_S
    return g + leap_seconds_at_gps(g + leap_seconds_at_gps(g))


def boot_ms(t_gps_s: float, boot_t_gps_s: float) -> int:
    """``time_boot_ms`` of a GPS time for a system that booted at ``boot_t_gps_s``."""
    return max(0, round((t_gps_s - boot_t_gps_s) * 1000.0)) & U32_MAX


# ------------------------------------------------------------------ satellites
_SYSTEM_INDEX = {c: i for i, c in enumerate(SYSTEMS)}


def sat_fields(sat_id: str) -> tuple[int, int]:
    """``"G05" -> (0, 5)`` (COOPNAV_GNSS_SYSTEM, satellite number)."""
    return _SYSTEM_INDEX[sat_id[0]], int(sat_id[1:])


def sat_name(gnss_id: int, sv_id: int) -> str:
    """``(0, 5) -> "G05"``."""
    return f"{SYSTEMS[gnss_id]}{sv_id:02d}"


# ------------------------------------------------------------------ positions and angles
def geodetic(pos_ecef_m) -> tuple[float, float, float]:
    """``(lat_rad, lon_rad, h_m)`` of an ECEF position, as Python floats."""
    lat, lon, h = frames.ecef2lla(pos_ecef_m)
    return float(lat), float(lon), float(h)


def e7(angle_rad: float) -> int:
    """An angle as a ``degE7`` field."""
    return round(math.degrees(angle_rad) * 1e7)


def lla_e7(pos_ecef_m) -> tuple[int, int, float]:
    """``(lat_e7, lon_e7, h_m)`` of an ECEF position."""
    lat, lon, h = geodetic(pos_ecef_m)
    return e7(lat), e7(lon), h


def rad_from_e7(v: int) -> float:
    """Radians of a ``degE7`` field."""
    return math.radians(v * E7)


def ecef_from_e7(lat_e7: int, lon_e7: int, h_m: float) -> np.ndarray:
    """ECEF of ``degE7`` latitude/longitude and a height in metres."""
    return frames.lla2ecef(rad_from_e7(lat_e7), rad_from_e7(lon_e7), h_m)


def lat_lon_e7_ok(lat_e7: int, lon_e7: int) -> bool:
    """A latitude in [-90, 90] deg and a longitude in [-180, 180] deg (INT32_MAX, the
    "unknown" value, is outside both)."""
    return abs(lat_e7) <= 900_000_000 and abs(lon_e7) <= 1_800_000_000


def alt_ok(h_m: float) -> bool:
    """A height (m) a vehicle can have; False for NaN."""
    return MIN_ALT_M < h_m < MAX_ALT_M


def attitude_ok(roll_rad: float, pitch_rad: float, yaw_rad: float) -> bool:
    """Euler angles in MAVLink ATTITUDE's ranges: roll and yaw in [-pi, pi], pitch in
    [-pi/2, pi/2] (3-2-1 angles), each to float32 rounding; False for NaN."""
    lim = math.pi + ANGLE_TOL_RAD
    return (
        abs(roll_rad) <= lim
        and abs(pitch_rad) <= math.pi / 2 + ANGLE_TOL_RAD
        and abs(yaw_rad) <= lim
    )


def wrap_pi(angle_rad: float) -> float:
    """An angle (difference) into [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def course_cdeg(east: float, north: float) -> int:
    """Course or heading of a horizontal velocity as a ``cdeg`` field in [0, 36000), or
    UINT16_MAX (unknown) below :data:`MIN_COURSE_SPEED_MPS`."""
    if math.hypot(east, north) <= MIN_COURSE_SPEED_MPS:
        return U16_MAX
    return round(math.degrees(math.atan2(east, north)) % 360.0 * 100) % 36000


# ------------------------------------------------------------------ integers
def u16(x: float) -> int:
    """Rounded into a uint16 field, saturating; non-finite -> UINT16_MAX (unknown)."""
    return U16_MAX if not math.isfinite(x) else min(max(round(x), 0), U16_MAX - 1)


def u32(x: float) -> int:
    """Rounded into a uint32 field, saturating; non-finite -> UINT32_MAX (unknown)."""
    return U32_MAX if not math.isfinite(x) else min(max(round(x), 0), U32_MAX - 1)


def i16(x: float) -> int:
    """Rounded into an int16 field, saturating; non-finite -> 0."""
    return min(max(round(x), -32767), 32767) if math.isfinite(x) else 0


def m_from_mm(v: int) -> float:
    """Metres of a uint32 ``mm`` field (NaN for UINT32_MAX, unknown)."""
    return v * MM if v != U32_MAX else math.nan


def finite(*vals: float) -> bool:
    """True when no value is NaN or infinite."""
    # one C-level sum instead of one isfinite call per value: NaN and inf propagate
    return math.isfinite(sum(vals))


# ------------------------------------------------------------------ modes
def rover_mode(custom_mode: int, base_mode: int) -> tuple[str, bool]:
    """``(mode name, armed)`` of an ArduPilot Rover HEARTBEAT (an unknown mode is named
    ``MODE<n>``)."""
    name = UGV_MODE_NAMES.get(custom_mode, f"MODE{custom_mode}")
    return name, bool(base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
