import datetime as dt

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from coopnav_mav.core import gnss_time as gt


def test_gps_epoch_is_zero():
    assert gt.gps_s_from_datetime(dt.datetime(1980, 1, 6), "gps") == 0.0


def test_leap_seconds_2021_and_utc_conversion():
    # GSDC 2022 epoch: utcTimeMillis 1619735725999 -> 2021-04-29 22:35:25.999 UTC
    utc = dt.datetime(2021, 4, 29, 22, 35, 25, 999000, tzinfo=dt.UTC)
    t = gt.gps_s_from_datetime(utc, "utc")
    assert gt.leap_seconds_at_utc(utc) == 18
    unix = 1619735725.999
    gps_unix_offset = 315964800.0  # 1980-01-06 in Unix seconds
    assert t == pytest.approx(unix - gps_unix_offset + 18, abs=1e-6)
    week, tow = gt.week_tow(t)
    assert week == 2155
    assert gt.datetime_from_gps_s(t, "utc") == utc


def test_leap_second_boundary_2017():
    before = dt.datetime(2016, 12, 31, 23, 59, 59, tzinfo=dt.UTC)
    after = dt.datetime(2017, 1, 1, 0, 0, 0, tzinfo=dt.UTC)
    # the leap second inserted at the end of 2016 makes the GPS gap two seconds
    assert gt.gps_s_from_datetime(after, "utc") - gt.gps_s_from_datetime(before, "utc") == 2.0


@given(st.floats(min_value=1e8, max_value=2e9))
def test_utc_round_trip(t):
    back = gt.gps_s_from_datetime(gt.datetime_from_gps_s(t, "utc"), "utc")
    assert back == pytest.approx(t, abs=1e-5)


def test_iso_parsing_and_errors():
    a = gt.gps_s_from_iso("2021-04-29T22:35:26Z")
    b = gt.gps_s_from_iso("2021-04-29T22:35:26+00:00")
    c = gt.gps_s_from_iso("2021-04-29T22:35:26", scale="gps")
    assert a == b == c + 18
    with pytest.raises(ValueError, match="ISO 8601"):
        gt.gps_s_from_iso("yesterday")
    with pytest.raises(ValueError, match="time scale"):
        gt.gps_s_from_datetime(dt.datetime(2020, 1, 1), "tai")


def test_week_wrap():
    assert gt.wrap_week_s(302401.0) == pytest.approx(-302399.0)
    assert gt.wrap_week_s(-302401.0) == pytest.approx(302399.0)
    w, tow = gt.week_tow(np.array([0.0, 604800.0 + 5.0]))
    assert list(w) == [0, 1] and list(tow) == [0.0, 5.0]
