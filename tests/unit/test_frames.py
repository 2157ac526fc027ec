import numpy as np
import pymap3d
import pytest
from hypothesis import given
from hypothesis import strategies as st

from coopnav_mav.core import frames

lat_s = st.floats(min_value=-1.5, max_value=1.5)
lon_s = st.floats(min_value=-np.pi, max_value=np.pi)
h_s = st.floats(min_value=-500.0, max_value=30000.0)


@given(lat_s, lon_s, h_s)
def test_lla_ecef_round_trip(lat, lon, h):
    p = frames.lla2ecef(lat, lon, h)
    la, lo, hh = frames.ecef2lla(p)
    assert float(la) == pytest.approx(lat, abs=1e-9)
    assert np.cos(float(lo) - lon) == pytest.approx(1.0, abs=1e-12)
    assert float(hh) == pytest.approx(h, abs=1e-4)


def test_equator_reference_values():
    p = frames.lla2ecef(0.0, 0.0, 0.0)
    np.testing.assert_allclose(p, [6378137.0, 0.0, 0.0], rtol=0, atol=1e-6)
    p = frames.lla2ecef(np.pi / 2, 0.0, 0.0)
    np.testing.assert_allclose(p, [0.0, 0.0, 6356752.314245], rtol=0, atol=1e-5)


@given(lat_s, lon_s, h_s, st.lists(st.floats(-5e4, 5e4), min_size=3, max_size=3))
def test_enu_round_trip_and_local_frame_agree(lat, lon, h, enu):
    enu = np.array(enu)
    x = frames.enu2ecef(enu, lat, lon, h)
    np.testing.assert_allclose(frames.ecef2enu(x, lat, lon, h), enu, rtol=0, atol=1e-5)
    lf = frames.LocalFrame(lat, lon, h)
    np.testing.assert_allclose(lf.enu2ecef(enu), x, rtol=0, atol=1e-5)
    np.testing.assert_allclose(lf.ecef2enu(x), enu, rtol=0, atol=1e-5)


def test_rotations_orthonormal_and_ned():
    R = frames.R_enu2ecef(0.7, -2.1)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0)
    Rn = frames.R_ned2ecef(0.7, -2.1)
    v = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(Rn @ frames.enu2ned(v), R @ v, atol=1e-14)
    np.testing.assert_array_equal(frames.ned2enu(frames.enu2ned(v)), v)


def test_azel_against_google_gsdc():
    """Google's GSDC 2022 az/el of G02 and G05 from its WLS fix (data README)."""
    rx = np.array([-2696236.766, -4297680.734, 3852385.341])
    sats = np.array(
        [[-2600140.391, -16940316.348, 20934409.434], [-5138415.925, -25635749.141, -4235201.040]]
    )
    az, el, rng = frames.azel(sats, rx)
    np.testing.assert_allclose(np.degrees(az), [43.773, 152.994], atol=0.01)
    np.testing.assert_allclose(np.degrees(el), [62.449, 27.170], atol=0.01)
    # cross-check against pymap3d's own aer
    a, e, r = pymap3d.ecef2aer(*sats.T, *frames.ecef2lla(rx), deg=False)
    np.testing.assert_allclose(az, a, atol=1e-9)
    np.testing.assert_allclose(el, e, atol=1e-9)
    np.testing.assert_allclose(rng, r, rtol=0, atol=1e-6)


@given(st.floats(0, 2 * np.pi - 1e-6), st.floats(-1.5, 1.5))
def test_azel_enu_round_trip(az, el):
    a, e = frames.azel_from_enu(frames.enu_from_azel([az], [el]))
    assert float(e[0]) == pytest.approx(el, abs=1e-9)
    if abs(el) < 1.5:
        assert np.cos(float(a[0]) - az) == pytest.approx(1.0, abs=1e-9)


def _pymap3d_lla(p):
    ell = pymap3d.Ellipsoid.from_name("wgs84")
    lat, lon, h = pymap3d.ecef2geodetic(p[..., 0], p[..., 1], p[..., 2], ell=ell, deg=False)
    return np.asarray(lat, float), np.asarray(lon, float), np.asarray(h, float)


@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([(), (1,), (2,), (9,), (3, 7), (1, 1), (0,)]),
    st.floats(-2e5, 2.6e7),
)
def test_ecef2lla_is_pymap3d_bit_for_bit(seed, shape, dr):
    """frames.ecef2lla is pymap3d's You (2000) written as the same numpy operations:
    equal bits and shapes, from below the surface to beyond the GNSS orbits."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(*shape, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    p = d * (6.371e6 + dr)
    for ours, theirs in zip(frames.ecef2lla(p), _pymap3d_lla(p), strict=True):
        assert ours.shape == theirs.shape and np.array_equal(ours, theirs)


@pytest.mark.parametrize(
    "p",
    [
        [0, 0, 6.35e6],
        [0, 0, -6.4e6],
        [0, 0, 0],
        [1e-9, 0, 6.36e6],
        [6.378e6, 0, 0],
        [[6.378e6, 0, 0], [0, 0, 6.4e6]],
    ],  # fmt: skip
)
def test_ecef2lla_poles_axis_and_centre_as_pymap3d(p):
    p = np.asarray(p, float)
    for ours, theirs in zip(frames.ecef2lla(p), _pymap3d_lla(p), strict=True):
        assert ours.shape == theirs.shape and np.array_equal(ours, theirs)


@given(st.floats(-np.pi, np.pi), st.floats(-2 * np.pi, 2 * np.pi))
@pytest.mark.parametrize("special", [None, (0.0, 0.0), (np.pi / 2, -0.0), (-np.pi / 2, np.pi)])
def test_R_enu2ecef_is_pymap3d_bit_for_bit(special, lat, lon):
    """R_enu2ecef is pymap3d's enu2uvw of the three unit vectors written out on floats:
    the same bytes, signed zeros included."""
    lat, lon = special or (lat, lon)
    eye = np.eye(3)
    theirs = np.array(pymap3d.enu2uvw(eye[0], eye[1], eye[2], lat, lon, deg=False), dtype=float)
    assert frames.R_enu2ecef(lat, lon).tobytes() == theirs.tobytes()
