"""GPS_INPUT from a solution: what ArduPilot's GPS_TYPE 14 reads, checked field by field
after pymavlink decodes the frame; an unusable solution is never sent."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.frames import LocalFrame, R_enu2ecef, ecef2lla
from coopnav_mav.core.gnss_time import gps_s_from_iso
from coopnav_mav.core.types import NavSolution
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.convert import gps_from_unix_us
from coopnav_mav.link.framing import FrameBuilder, FrameParser
from coopnav_mav.link.gpsinput import IGNORE_FLAGS, gps_input_message, usable

T = gps_s_from_iso("2024-03-05T12:00:07.25Z")
FRAME = LocalFrame(math.radians(39.6), math.radians(-79.9), 300.0)
OK = NavHealth.INITIALISED | NavHealth.GNSS_OK


def _solution(health=OK, vel_enu=(3.0, -4.0, 0.5)):
    pos = FRAME.enu2ecef([10.0, -20.0, 30.0])
    lat, lon, _ = ecef2lla(pos)  # the velocity's ENU is the solution's own
    vel = R_enu2ecef(float(lat), float(lon)) @ np.array(vel_enu)
    cov = np.array([[4.0, 0.5, 0.0], [0.5, 9.0, 0.0], [0.0, 0.0, 25.0]])
    return NavSolution(T, 41, pos, vel, cov, 12.0, 2.1, 1.7, num_sats_used=7, health=health)


def test_gps_input_fields_after_the_wire():
    c = Codec()
    sol = _solution()
    msg = gps_input_message(c.m, sol)
    part = c.encode_message(msg)
    (fr,) = FrameParser(c.crc_extra).feed(FrameBuilder(250, 191).build(*part))
    got = c.message(fr)
    assert got.get_type() == "GPS_INPUT"
    lat, lon, h = pymap3d.ecef2geodetic(*sol.pos_ecef_m)
    assert got.lat == round(lat * 1e7) and got.lon == round(lon * 1e7)
    assert got.alt == pytest.approx(h, abs=1e-4)  # float32 at ~330 m: 3e-5 m steps
    # NED velocity: north -4, east 3, down -0.5
    np.testing.assert_allclose([got.vn, got.ve, got.vd], [-4.0, 3.0, -0.5], rtol=0, atol=1e-5)
    assert got.horiz_accuracy == pytest.approx(3.0) and got.vert_accuracy == pytest.approx(5.0)
    assert got.fix_type == 3 and got.satellites_visible == 7
    assert got.ignore_flags == IGNORE_FLAGS
    assert got.time_week * 604800 + got.time_week_ms / 1000 == pytest.approx(T, abs=1e-3)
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
