"""Stateless wire conversions: closed-form values, saturation, unknown markers, round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from coopnav_mav.core import frames
from coopnav_mav.link import convert as cv


@pytest.mark.parametrize(
    ("east", "north", "cdeg"),
    [(0.0, 1.0, 0), (1.0, 0.0, 9000), (0.0, -2.0, 18000), (-1.0, 0.0, 27000),
     (1.0, 1.0, 4500), (-1e-3, 5.0, 35999), (0.05, 0.05, cv.U16_MAX)],
)  # fmt: skip
def test_course_cdeg(east, north, cdeg):
    assert cv.course_cdeg(east, north) == cdeg


def test_saturating_integers_and_unknown_markers():
    assert (cv.u16(-3.0), cv.u16(70000.0), cv.u16(math.nan)) == (0, 65534, cv.U16_MAX)
    assert (cv.u32(12.5), cv.u32(math.inf), cv.u32(1e12)) == (12, cv.U32_MAX, cv.U32_MAX - 1)
    assert (cv.i16(-1e6), cv.i16(40000.0), cv.i16(math.nan)) == (-32767, 32767, 0)
    assert cv.m_from_mm(1234) == pytest.approx(1.234) and math.isnan(cv.m_from_mm(cv.U32_MAX))


def test_lat_lon_and_height_checks():
    assert cv.lat_lon_e7_ok(900_000_000, -1_800_000_000)
    assert not cv.lat_lon_e7_ok(900_000_001, 0) and not cv.lat_lon_e7_ok(0, cv.I32_MAX)
    assert cv.alt_ok(-100.0) and not cv.alt_ok(2e5) and not cv.alt_ok(math.nan)


@given(lat=st.floats(-89.9, 89.9), lon=st.floats(-179.9, 179.9), h=st.floats(-400.0, 9000.0))
def test_degE7_round_trip_within_a_centimetre(lat, lon, h):
    pos = frames.lla2ecef(math.radians(lat), math.radians(lon), h)
    la, lo, hh = cv.lla_e7(pos)
    assert cv.lat_lon_e7_ok(la, lo) and abs(la - lat * 1e7) <= 0.51 and abs(hh - h) < 1e-6
    np.testing.assert_allclose(cv.ecef_from_e7(la, lo, hh), pos, rtol=0, atol=0.012)


def test_satellite_ids_and_rover_modes():
    assert cv.sat_fields("C21") == (3, 21) and cv.sat_name(1, 3) == "R03"
    assert cv.rover_mode(15, 128 | 1) == ("GUIDED", True)
    assert cv.rover_mode(4, 1) == ("HOLD", False) and cv.rover_mode(11, 0) == ("MODE11", False)


def test_boot_ms_wraps_and_never_goes_negative():
    assert cv.boot_ms(100.25, 100.0) == 250 and cv.boot_ms(99.0, 100.0) == 0
    assert cv.boot_ms(100.0 + 2**32 / 1000 + 1.0, 100.0) == 1000
