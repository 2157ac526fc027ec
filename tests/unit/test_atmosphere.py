"""Troposphere and ionosphere models: closed-form values and limiting behaviour."""

import numpy as np
import pytest

from coopnav_mav.core import atmosphere as atm


def test_saastamoinen_zenith_at_sea_level():
    # P = 1013.25 hPa, T = 288.16 K; at 45 deg the latitude term vanishes
    zhd, zwd = atm.tropo_zenith_m(np.radians(45.0), 0.0, rel_humidity=0.0)
    assert zhd == pytest.approx(0.0022768 * 1013.25, abs=1e-12)
    assert zwd == 0.0
    _, zwd = atm.tropo_zenith_m(np.radians(45.0), 0.0, rel_humidity=0.5)
    t = 288.16
    e = 6.108 * 0.5 * np.exp((17.15 * t - 4684.0) / (t - 38.45))
    assert zwd == pytest.approx(0.002277 * (1255.0 / t + 0.05) * e, abs=1e-12)
    assert 0.05 < zwd < 0.2


def test_zenith_delay_falls_with_height_and_broadcasts():
    zhd, zwd = atm.tropo_zenith_m(0.7, np.array([0.0, 1000.0, 3000.0]))
    assert np.all(np.diff(zhd) < 0) and np.all(np.diff(zwd) < 0)
    assert zhd[1] / zhd[0] == pytest.approx(((1 - 2.2557e-5 * 1000) ** 5.2568), rel=2e-3)


def test_mapping_function():
    assert atm.tropo_mapping(np.pi / 2) == pytest.approx(1.001 / np.sqrt(1.002001), rel=1e-12)
    el = np.radians([5.0, 10.0, 30.0, 60.0])
    m = atm.tropo_mapping(el)
    assert np.all(np.diff(m) < 0)
    # close to 1/sin(el) away from the horizon, finite at it
    np.testing.assert_allclose(m[2:], 1 / np.sin(el[2:]), rtol=5e-3)
    assert np.isfinite(atm.tropo_mapping(0.0)) and atm.tropo_mapping(-0.1) == atm.tropo_mapping(0.0)


def test_slant_is_zenith_times_mapping():
    lat, h, el = 0.3, 250.0, np.radians(20.0)
    zhd, zwd = atm.tropo_zenith_m(lat, h)
    assert atm.tropo_slant_m(lat, h, el) == pytest.approx(
        (zhd + zwd) * atm.tropo_mapping(el), abs=1e-12
    )


def test_klobuchar_night_floor_and_day_peak():
    c = 299_792_458.0
    el = np.pi / 2  # zenith: F = 1 + 16 (0.53 - 0.5)^3
    f = 1 + 16 * 0.03**3
    # local time 02:00 at lon 0 -> night: 5 ns times the obliquity factor
    night = atm.klobuchar_m(0.0, 0.0, 0.0, el, 2 * 3600.0)
    assert night == pytest.approx(c * f * 5e-9, abs=1e-12)
    # 14:00 local: the cosine peak, 5 ns + AMP(phi_m)
    day = atm.klobuchar_m(0.0, 0.0, 0.0, el, 14 * 3600.0)
    psi = 0.0137 / (0.5 + 0.11) - 0.022
    phi_i = psi  # az = 0: the pierce point is psi north of the equator
    lam_i = 0.0
    phi_m = phi_i + 0.064 * np.cos((lam_i - 1.617) * np.pi)
    a = atm.KLOBUCHAR_DEFAULT_ALPHA
    amp = max(a[0] + a[1] * phi_m + a[2] * phi_m**2 + a[3] * phi_m**3, 0.0)
    assert day == pytest.approx(c * f * (5e-9 + amp), abs=1e-9)
    assert day > night
    # lower elevation, longer path
    assert atm.klobuchar_m(0.0, 0.0, 0.0, np.radians(15.0), 14 * 3600.0) > 2 * day
