"""The autopilot's navigation messages (GPS_INPUT, ODOMETRY, GLOBAL_POSITION_SENSOR,
SET_GPS_GLOBAL_ORIGIN) from a fused state, decoded by pymavlink's own stock dialects
(ardupilotmega and common, as ArduPilot and PX4 build theirs) and checked field by field
against pymap3d; the constant-velocity extrapolation against its closed form; an unusable
solution is never sent."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega, common

from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.frames import LocalFrame, R_enu2ecef, ecef2lla
from coopnav_mav.core.fused import FusedState
from coopnav_mav.core.gnss_time import gps_s_from_iso
from coopnav_mav.core.ins import q_b2e_from_euler, quat_to_dcm
from coopnav_mav.core.types import NavSolution
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.convert import gps_from_unix_us
from coopnav_mav.link.framing import FrameBuilder
from coopnav_mav.link.navmsgs import (
    IGNORE_FLAGS,
    global_position_sensor_message,
    gps_input_message,
    odometry_message,
    set_gps_global_origin_message,
    usable,
)

T = gps_s_from_iso("2024-03-05T12:00:07.25Z")
FRAME = LocalFrame(math.radians(39.6), math.radians(-79.9), 300.0)
OK = NavHealth.INITIALISED | NavHealth.GNSS_OK
STOCK = {"ardupilotmega": ardupilotmega, "common": common}


def _solution(health=OK, vel_enu=(3.0, -4.0, 0.5)):
    pos = FRAME.enu2ecef([10.0, -20.0, 30.0])
    lat, lon, _ = ecef2lla(pos)  # the velocity's ENU is the solution's own
    vel = R_enu2ecef(float(lat), float(lon)) @ np.array(vel_enu)
    cov = np.array([[4.0, 0.5, 0.0], [0.5, 9.0, 0.0], [0.0, 0.0, 25.0]])
    return NavSolution(T, 41, pos, vel, cov, 12.0, 2.1, 1.7, num_sats_used=7, health=health)


def _state(yaw_deg=30.0, seed=1):
    """A fused state with a random full covariance and an attitude (ECEF)."""
    sol = _solution()
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(18, 18)) * 0.3
    P = A @ A.T + np.diag(rng.uniform(0.5, 4.0, 18))
    lat, lon, _ = ecef2lla(sol.pos_ecef_m)
    q = q_b2e_from_euler(0.05, -0.03, math.radians(yaw_deg), float(lat), float(lon))
    return FusedState.of_epoch(sol, P, q)


def _stock_decode(msg, sysid=250):
    """The message as our link frames it, parsed by each stock pymavlink dialect."""
    c = Codec()
    raw = FrameBuilder(sysid, 191).build(*c.encode_message(msg))
    out = {}
    for name, dialect in STOCK.items():
        mav = dialect.MAVLink(None)
        (got,) = mav.parse_buffer(raw)
        assert got.get_type() == msg.get_type(), name
        out[name] = got
    return out


def test_extrapolation_is_the_constant_velocity_closed_form():
    st = _state()
    x = st.at(T + 0.73)
    dt = (T + 0.73) - T  # as GPS time rounds it
    np.testing.assert_allclose(
        x.pos_ecef_m, st.pos_ecef_m + st.vel_ecef_mps * dt, rtol=0, atol=1e-8
    )
    P = st.cov_pv_ecef
    pp = P[:3, :3] + dt * (P[:3, 3:] + P[3:, :3]) + dt**2 * P[3:, 3:]
    np.testing.assert_allclose(x.cov_pv_ecef[:3, :3], pp, rtol=1e-12, atol=0)
    np.testing.assert_allclose(
        x.cov_pv_ecef[:3, 3:], P[:3, 3:] + dt * P[3:, 3:], rtol=1e-12, atol=0
    )
    np.testing.assert_array_equal(x.cov_pv_ecef[3:, 3:], P[3:, 3:])
    assert x.age_s == pytest.approx(dt) and x.epoch_seq == st.epoch_seq
    with pytest.raises(ValueError):
        x.at(T + 1.0)  # only from the epoch's own state


def test_gps_input_fields_after_the_wire():
    st = _state().at(T + 0.35)
    for got in _stock_decode(gps_input_message(Codec().m, st)).values():
        lat, lon, h = pymap3d.ecef2geodetic(*st.pos_ecef_m)
        assert got.lat == round(lat * 1e7) and got.lon == round(lon * 1e7)
        assert got.alt == pytest.approx(h, abs=1e-4)  # the ellipsoidal height, float32
        vn, ve, vd = pymap3d.ecef2nedv(*st.vel_ecef_mps, lat, lon)
        np.testing.assert_allclose([got.vn, got.ve, got.vd], [vn, ve, vd], rtol=0, atol=1e-5)
        R = R_enu2ecef(math.radians(lat), math.radians(lon))
        enu = R.T @ st.cov_pv_ecef[:3, :3] @ R
        venu = R.T @ st.cov_pv_ecef[3:, 3:] @ R
        assert got.horiz_accuracy == pytest.approx(math.sqrt(np.linalg.eigvalsh(enu[:2, :2])[-1]))
        assert got.vert_accuracy == pytest.approx(math.sqrt(enu[2, 2]))
        assert got.speed_accuracy == pytest.approx(math.sqrt(np.linalg.eigvalsh(venu)[-1]))
        assert got.fix_type == 3 and got.satellites_visible == 7
        assert got.ignore_flags == IGNORE_FLAGS  # HDOP and VDOP not known
        assert got.time_week * 604800 + got.time_week_ms / 1000 == pytest.approx(T + 0.35, abs=1e-3)
        assert gps_from_unix_us(got.time_usec) == pytest.approx(T + 0.35, abs=1e-6)


def test_global_position_sensor_is_296_with_the_ellipsoidal_height():
    st = _state().at(T + 0.05)
    msg = global_position_sensor_message(Codec().m, st, target_system=1, time_usec=123_456_789,
                                         processing_time_us=4321)  # fmt: skip
    for got in _stock_decode(msg).values():
        assert got.get_msgId() == 296 and got.id == 0  # the message's id; the sensor's
        assert got.target_system == 1 and got.target_component == 0
        lat, lon, h = pymap3d.ecef2geodetic(*st.pos_ecef_m)
        assert got.lat == round(lat * 1e7) and got.lon == round(lon * 1e7)
        assert got.alt_ellipsoid == pytest.approx(h, abs=1e-4) and math.isnan(got.alt)
        R = R_enu2ecef(math.radians(lat), math.radians(lon))
        enu = R.T @ st.cov_pv_ecef[:3, :3] @ R
        assert got.eph == pytest.approx(math.sqrt(np.linalg.eigvalsh(enu[:2, :2])[-1]))
        assert got.epv == pytest.approx(math.sqrt(enu[2, 2]))
        assert got.source == common.GLOBAL_POSITION_SRC_ESTIMATOR and got.flags == 0
        assert got.time_usec == 123_456_789 and got.processing_time == 4321


def _unpack_triu(v) -> np.ndarray:
    M = np.zeros((6, 6))
    M[np.triu_indices(6)] = v
    return M + np.triu(M, 1).T


@pytest.mark.parametrize("yaw_deg", [30.0, -135.0])
def test_odometry_in_the_origins_ned_with_body_velocity(yaw_deg):
    st = _state(yaw_deg).at(T + 0.45)
    origin = LocalFrame(math.radians(39.6001), math.radians(-79.9002), 280.0)
    msg = odometry_message(Codec().m, st, origin, time_usec=5_000_000, reset_counter=3)
    for got in _stock_decode(msg).values():
        assert (got.frame_id, got.child_frame_id) == (
            common.MAV_FRAME_LOCAL_FRD, common.MAV_FRAME_BODY_FRD,
        )  # fmt: skip
        lat0, lon0, h0 = (math.degrees(origin.lat0_rad), math.degrees(origin.lon0_rad), 280.0)
        ned = pymap3d.ecef2ned(*st.pos_ecef_m, lat0, lon0, h0)
        np.testing.assert_allclose([got.x, got.y, got.z], ned, rtol=0, atol=2e-3)  # float32
        # q turns the body velocity into the origin's NED
        C = quat_to_dcm(np.array(got.q, float))
        v_ned = pymap3d.ecef2nedv(*st.vel_ecef_mps, lat0, lon0)
        np.testing.assert_allclose(C @ [got.vx, got.vy, got.vz], v_ned, rtol=0, atol=1e-5)
        att_ned = np.array(pymap3d.ecef2nedv(*(quat_to_dcm(st.q_b2e_wxyz) @ [1, 0, 0]), lat0, lon0))
        np.testing.assert_allclose(C @ [1, 0, 0], att_ned, rtol=0, atol=1e-6)  # its nose
        # the position covariance rotated to NED; angular rates unknown
        R = R_enu2ecef(origin.lat0_rad, origin.lon0_rad) @ np.array(
            [[0, 1, 0], [1, 0, 0], [0, 0, -1]], float)  # NED -> ECEF  # fmt: skip
        pose = _unpack_triu(got.pose_covariance)
        np.testing.assert_allclose(pose[:3, :3], R.T @ st.cov_pv_ecef[:3, :3] @ R, rtol=1e-5,
                                   atol=1e-6)  # fmt: skip
        assert np.allclose(pose[:3, 3:], 0) and np.all(np.linalg.eigvalsh(pose[3:, 3:]) > 0)
        assert np.trace(pose[3:, 3:]) == pytest.approx(np.trace(st.att_cov_ecef_rad2), rel=1e-5)
        vel = np.array(got.velocity_covariance)
        B = C.T @ R.T
        np.testing.assert_allclose(_unpack_triu(np.nan_to_num(vel))[:3, :3],
                                   B @ st.cov_pv_ecef[3:, 3:] @ B.T, rtol=1e-4, atol=1e-6)  # fmt: skip
        assert math.isfinite(vel[0]) and math.isnan(vel[15]) and math.isnan(vel[20])
        assert all(math.isnan(v) for v in (got.rollspeed, got.pitchspeed, got.yawspeed))
        assert got.time_usec == 5_000_000 and got.reset_counter == 3
        assert got.estimator_type == common.MAV_ESTIMATOR_TYPE_GPS_INS


def test_set_gps_global_origin_altitude_is_the_ellipsoidal_height_in_mm():
    lla = (math.radians(39.6), math.radians(-79.9), 301.2345)
    msg = set_gps_global_origin_message(Codec().m, lla, target_system=1, t_gps_s=T)
    for got in _stock_decode(msg).values():
        assert (got.latitude, got.longitude) == (396000000, -799000000)
        assert got.altitude == 301234 and got.target_system == 1
        assert gps_from_unix_us(got.time_usec) == pytest.approx(T, abs=1e-6)


@pytest.mark.parametrize(
    "health, ok",
    [
        (OK, True),
        (NavHealth.INITIALISED, True),
        (OK | NavHealth.DEGRADED, False),  # coasting, or sigma beyond the limit
        (NavHealth(0), False),  # not initialised (the lockstep placeholder)
    ],
)
def test_only_a_usable_solution_is_sent(health, ok):
    assert usable(_solution(health)) is ok


def test_non_finite_is_not_usable():
    s = _solution()
    bad = NavSolution(s.t_gps_s, s.epoch_seq, np.full(3, np.nan), s.vel_ecef_mps,
                      s.pos_cov_enu_m2, health=OK)  # fmt: skip
    assert not usable(bad)
