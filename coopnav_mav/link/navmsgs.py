"""The navigation messages an autopilot reads from the companion (``coopnav run --output``),
each built from a :class:`~coopnav_mav.core.fused.FusedState` with its own datum.

| message | read by | position | altitude | accuracy |
|---|---|---|---|---|
| ODOMETRY (331) | ArduPilot (``VISO_TYPE`` 3, its preferred external navigation input), PX4 (EKF2 external vision) | local NED metres from the origin (SET_GPS_GLOBAL_ORIGIN) | ``z`` down from the origin | ``pose_covariance``, ``velocity_covariance`` |
| GPS_INPUT (232) | ArduPilot ``GPS_TYPE`` 14 | lat/lon degE7 | ``alt``: the **ellipsoidal** height | ``horiz_accuracy``, ``vert_accuracy``, ``speed_accuracy`` (1 sigma) |
| GLOBAL_POSITION_SENSOR (296) | PX4 (auxiliary global position) | lat/lon degE7 | ``alt_ellipsoid``; ``alt`` (MSL) NaN, its invalid value | ``eph``, ``epv`` (1 sigma) |
| SET_GPS_GLOBAL_ORIGIN (48) | both: the origin of ODOMETRY's frame | lat/lon degE7 | ``altitude`` mm: the ellipsoidal height | |

Altitudes: coopnav has no geoid model; every height it computes is above the WGS84
ellipsoid.  GPS_INPUT's ``alt`` is AMSL in MAVLink, so what an autopilot reads there is
the ellipsoidal height, the local geoid undulation (tens of metres) above its AMSL: set its
altitude source accordingly (baro or rangefinder for height; ``EK3_SRC1_POSZ``).  ODOMETRY
carries heights relative to its origin, whose datum cancels; GLOBAL_POSITION_SENSOR has a
field for the ellipsoidal height and gets it.

ODOMETRY's frames are the one pair ArduPilot accepts (``GCS_MAVLINK::handle_odometry``
drops any other): ``frame_id`` MAV_FRAME_LOCAL_FRD with its axes north, east, down about
the origin (an FRD world frame of heading 0 *is* NED; PX4 reads the pair too, pose in an
FRD world frame), ``child_frame_id`` MAV_FRAME_BODY_FRD: the velocity in the body frame,
which the autopilot rotates by ``q`` (body to that NED frame).  The pose covariance's
roll/pitch/yaw are the attitude error's rotation vector in the heading frame (NED turned
by the yaw: first order in the tilt, exact for a level vehicle); angular rates are not
estimated (NaN, and NaN in their covariance rows).

Horizontal sigma (GPS_INPUT's ``horiz_accuracy``, GLOBAL_POSITION_SENSOR's ``eph``): the
square root of the horizontal covariance's largest eigenvalue (its worst direction); the
speed accuracy is the velocity covariance's, likewise.

Only a usable solution is sent (:func:`usable`): initialised, not degraded, finite.
"""

from __future__ import annotations

import math

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.fused import FusedState
from coopnav_mav.core.gnss_time import week_tow
from coopnav_mav.core.ins import dcm_to_quat, quat_to_dcm
from coopnav_mav.core.types import NavSolution
from coopnav_mav.link.convert import e7, geodetic, unix_us_from_gps

FIX_3D = 3
IGNORE_HDOP = 2
IGNORE_VDOP = 4
IGNORE_FLAGS = IGNORE_HDOP | IGNORE_VDOP
MAV_FRAME_LOCAL_FRD = 20
MAV_FRAME_BODY_FRD = 12
MAV_ESTIMATOR_TYPE_GPS_INS = 5
GLOBAL_POSITION_SRC_ESTIMATOR = 6
QUALITY_UNKNOWN = 0
_TRIU6 = np.triu_indices(6)  # MAVLink's row-major upper triangle of a 6x6 covariance


def usable(sol: NavSolution) -> bool:
    """Good enough to hand to an autopilot: initialised, not degraded, finite."""
    h = NavHealth(sol.health)
    return (
        bool(h & NavHealth.INITIALISED)
        and not h & NavHealth.DEGRADED
        and bool(np.all(np.isfinite(sol.pos_ecef_m)))
        and bool(np.all(np.isfinite(sol.vel_ecef_mps)))
    )


def _max_sigma(cov: np.ndarray) -> float:
    """Square root of a covariance's largest eigenvalue (its worst direction's sigma)."""
    return float(math.sqrt(max(float(np.linalg.eigvalsh(cov)[-1]), 0.0)))


def ned_cov(st: FusedState, lat_rad: float, lon_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """``(position, velocity)`` covariance in the NED frame at ``lat/lon``."""
    R = frames.R_ned2ecef(lat_rad, lon_rad)
    P = st.cov_pv_ecef
    return R.T @ P[0:3, 0:3] @ R, R.T @ P[3:6, 3:6] @ R


def gps_input_message(m, st: FusedState, gps_id: int = 0):
    """GPS_INPUT (dialect module ``m``): the state at its instant as a 3D fix (``time_usec``
    UNIX microseconds, ``time_week``/``time_week_ms`` GPS time; ``alt`` ellipsoidal)."""
    lat, lon, h = geodetic(st.pos_ecef_m)
    vn, ve, vd = (frames.R_ned2ecef(lat, lon).T @ st.vel_ecef_mps).tolist()
    pos, vel = ned_cov(st, lat, lon)
    week, tow = week_tow(st.t_gps_s)
    return m.MAVLink_gps_input_message(
        unix_us_from_gps(st.t_gps_s), gps_id, IGNORE_FLAGS, int(round(tow * 1000.0)), int(week),
        FIX_3D, e7(lat), e7(lon), float(h), 0.0, 0.0, float(vn), float(ve), float(vd),
        _max_sigma(vel), _max_sigma(pos[0:2, 0:2]), float(math.sqrt(max(pos[2, 2], 0.0))),
        min(int(st.num_sats_used), 255), 0,
    )  # fmt: skip


def global_position_sensor_message(
    m, st: FusedState, *, target_system: int, time_usec: int, processing_time_us: int
):
    """GLOBAL_POSITION_SENSOR: ``time_usec`` the state's instant in the autopilot's clock,
    ``processing_time`` its age when sent (us), source ESTIMATOR, ``alt_ellipsoid``."""
    lat, lon, h = geodetic(st.pos_ecef_m)
    pos, _ = ned_cov(st, lat, lon)
    return m.MAVLink_global_position_sensor_message(
        target_system, 0, 0, int(time_usec), max(0, min(int(processing_time_us), 2**32 - 1)),
        GLOBAL_POSITION_SRC_ESTIMATOR, 0, e7(lat), e7(lon), float(h), math.nan,
        _max_sigma(pos[0:2, 0:2]), float(math.sqrt(max(pos[2, 2], 0.0))),
    )  # fmt: skip


def odometry_message(m, st: FusedState, origin: frames.LocalFrame, *, time_usec: int,
                     reset_counter: int = 0):  # fmt: skip
    """ODOMETRY in the origin's NED frame (module docstring: LOCAL_FRD of heading 0, body
    FRD velocity), ``time_usec`` the state's instant in the autopilot's clock."""
    R_n = frames.R_ned2ecef(origin.lat0_rad, origin.lon0_rad)  # NED (origin) -> ECEF
    x, y, z = frames.enu2ned(origin.ecef2enu(st.pos_ecef_m)).tolist()
    C_b2n = R_n.T @ quat_to_dcm(st.q_b2e_wxyz) if np.all(np.isfinite(st.q_b2e_wxyz)) else None
    pose = np.zeros((6, 6))
    pose[0:3, 0:3] = R_n.T @ st.cov_pv_ecef[0:3, 0:3] @ R_n
    vel = np.full((6, 6), math.nan)
    vel[0:3, 3:6] = vel[3:6, 0:3] = 0.0
    if C_b2n is None:
        q = [math.nan, 0.0, 0.0, 0.0]
        v_b = [math.nan] * 3
        pose[3:6, 3:6] = math.nan
    else:
        q = dcm_to_quat(C_b2n).tolist()
        v_b = (C_b2n.T @ R_n.T @ st.vel_ecef_mps).tolist()
        yaw = math.atan2(C_b2n[1, 0], C_b2n[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        R_h = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # heading frame -> NED
        T = R_h.T @ R_n.T  # ECEF axes -> heading-frame axes
        pose[3:6, 3:6] = T @ st.att_cov_ecef_rad2 @ T.T
        B = C_b2n.T @ R_n.T  # ECEF -> body FRD
        vel[0:3, 0:3] = B @ st.cov_pv_ecef[3:6, 3:6] @ B.T
    return m.MAVLink_odometry_message(
        int(time_usec), MAV_FRAME_LOCAL_FRD, MAV_FRAME_BODY_FRD, x, y, z, q, *v_b,
        math.nan, math.nan, math.nan, pose[_TRIU6].tolist(), vel[_TRIU6].tolist(),
        reset_counter & 0xFF, MAV_ESTIMATOR_TYPE_GPS_INS, QUALITY_UNKNOWN,
    )  # fmt: skip


def set_gps_global_origin_message(m, origin_lla: tuple[float, float, float], *,
                                  target_system: int, t_gps_s: float):  # fmt: skip
    """SET_GPS_GLOBAL_ORIGIN of ``(lat_rad, lon_rad, h_m)``; ``altitude`` the ellipsoidal
    height in mm (module docstring)."""
    lat, lon, h = origin_lla
    return m.MAVLink_set_gps_global_origin_message(
        target_system, e7(lat), e7(lon), round(h * 1000.0), unix_us_from_gps(t_gps_s)
    )
