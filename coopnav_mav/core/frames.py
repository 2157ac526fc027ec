"""Coordinate frames: WGS-84 geodetic (LLA), ECEF and local ENU/NED; satellite az/el.

All geodesy goes through pymap3d (one well-tested source; pymap3d derives every transform
from a few primitives, and so do we).  Angles are radians; heights are ellipsoidal metres.

Frame conventions:

* ENU at a reference point (lat0, lon0, h0): x east, y north, z up (ellipsoid normal).
* NED: x north, y east, z down; ``ned = [enu[1], enu[0], -enu[2]]``.
* ``R_enu2ecef(lat, lon)`` has the ENU axes as its columns, so ``v_ecef = R @ v_enu``.
* azimuth is clockwise from north in [0, 2*pi); elevation above the local horizontal plane.
"""

from __future__ import annotations

import numpy as np
import pymap3d

from coopnav_mav.core.constants import OMEGA_E_WGS84_RPS

OMEGA_E_RPS = OMEGA_E_WGS84_RPS  # the INS and gravity models' Earth rate (WGS-84)
_ELL = pymap3d.Ellipsoid.from_name("wgs84")


def lla2ecef(lat_rad, lon_rad, h_m) -> np.ndarray:
    """Geodetic -> ECEF; broadcasts, returns ``(..., 3)`` metres."""
    x, y, z = pymap3d.geodetic2ecef(lat_rad, lon_rad, h_m, ell=_ELL, deg=False)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1).astype(float)


# pymap3d's constants, computed as it computes them (the same bits), once
_A_M = float(_ELL.semimajor_axis)
_B_M = float(_ELL.semiminor_axis)
_E_M = float(np.sqrt(_A_M**2 - _B_M**2))
_E2 = float(np.float64(_E_M) ** 2)
_A2 = float(np.float64(_A_M) ** 2)
_B2 = float(np.float64(_B_M) ** 2)
_TWO_E = 2 * _E_M
_A_OVER_B = _A_M / _B_M
_LIM_PI2 = float(np.pi / 2 - np.finfo(float).eps)
_DEGENERATE_M = 1e-6  # |u| or the distance from the axis below this: pymap3d's own branches


def ecef2lla(pos_ecef_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF ``(..., 3)`` -> (lat_rad, lon_rad, h_m): You (2000), closed form, no iteration.

    pymap3d's ``ecef2geodetic`` computes exactly this, but through boolean-mask indexing,
    ``isclose`` and per-call ellipsoid arithmetic that cost ~180 us a call however small the
    input, and the filter, the planner and the simulator's receivers call it for one point
    some 20 times an epoch (the hot path of the lockstep pipeline and the replay).  Written
    here as the same sequence of numpy operations on the same constants, so the results
    are pymap3d's bit for bit (``tests/unit/test_frames.py`` holds them equal); a point on
    the polar axis or at the Earth's centre, where pymap3d takes its special branches, goes
    to pymap3d itself.  Shapes as pymap3d's: the latitude squeezed, the others as given."""
    p = np.asarray(pos_ecef_m, dtype=float)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    x2, y2, z2 = x**2, y**2, z**2
    r2e = np.sqrt(x2 + y2 + z2) ** 2 - _E2  # pymap3d's r**2 - E**2, r = |p|
    u = np.sqrt(0.5 * r2e + 0.5 * np.hypot(r2e, _TWO_E * z))
    hxy = np.hypot(x, y)
    if not np.minimum(u, hxy).min(initial=np.inf) > _DEGENERATE_M:
        lat, lon, h = pymap3d.ecef2geodetic(x, y, z, ell=_ELL, deg=False)
        return np.asarray(lat, float), np.asarray(lon, float), np.asarray(h, float)
    huE = np.hypot(u, _E_M)
    beta = np.arctan(huE / u * z / hxy)
    sb, cb = np.sin(beta), np.cos(beta)
    beta += ((_B_M * u - _A_M * huE + _E2) * sb) / (_A_M * huE / cb - _E2 * cb)
    lat = np.arctan(_A_OVER_B * np.tan(beta))
    lon = np.arctan2(y, x)
    cos_beta = np.cos(beta)
    if not np.abs(beta).max(initial=0.0) < _LIM_PI2:  # pymap3d's float32 patch at the poles
        lat = np.where(beta >= _LIM_PI2, np.pi / 2, lat)
        lat = np.where(beta <= -_LIM_PI2, -np.pi / 2, lat)
        cos_beta = np.where(np.abs(beta) >= _LIM_PI2, 0.0, cos_beta)
    h = np.asarray(np.hypot(z - _B_M * np.sin(beta), hxy - _A_M * cos_beta), dtype=float)
    np.negative(h, out=h, where=x2 / _A2 + y2 / _A2 + z2 / _B2 < 1)  # inside the ellipsoid
    return np.asarray(lat.squeeze(), float), np.asarray(lon, float), h


def R_enu2ecef(lat_rad: float, lon_rad: float) -> np.ndarray:
    """3x3 rotation whose columns are the local east, north, up axes in ECEF.

    pymap3d's ``enu2uvw`` of the three unit vectors, ``t = cos(lat) up - sin(lat) north``,
    ``w = sin(lat) up + cos(lat) north``, ``u = cos(lon) t - sin(lon) east``,
    ``v = sin(lon) t + cos(lon) east``, written out on floats with numpy's sine and cosine
    (the same bits, signed zeros included; ``tests/unit/test_frames.py``): pymap3d's call
    costs five times more, and the filter and the planner ask for it a dozen times an epoch."""
    cl, sl = float(np.cos(lat_rad)), float(np.sin(lat_rad))
    co, so = float(np.cos(lon_rad)), float(np.sin(lon_rad))
    rows: tuple[list[float], list[float], list[float]] = ([], [], [])
    for east, north, up in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
        t = cl * up - sl * north
        rows[0].append(co * t - so * east)
        rows[1].append(so * t + co * east)
        rows[2].append(sl * up + cl * north)
    return np.array(rows)  # row i = ECEF component i of (e, n, u) unit vectors


def R_ned2ecef(lat_rad: float, lon_rad: float) -> np.ndarray:
    """3x3 rotation whose columns are the local north, east, down axes in ECEF."""
    r = R_enu2ecef(lat_rad, lon_rad)
    return np.column_stack((r[:, 1], r[:, 0], -r[:, 2]))


def ecef2enu(pos_ecef_m, lat0_rad: float, lon0_rad: float, h0_m: float) -> np.ndarray:
    """ECEF positions ``(..., 3)`` -> ENU about (lat0, lon0, h0)."""
    p = np.asarray(pos_ecef_m, dtype=float)
    e, n, u = pymap3d.ecef2enu(
        p[..., 0], p[..., 1], p[..., 2], lat0_rad, lon0_rad, h0_m, ell=_ELL, deg=False
    )
    return np.stack(np.broadcast_arrays(e, n, u), axis=-1).astype(float)


def enu2ecef(pos_enu_m, lat0_rad: float, lon0_rad: float, h0_m: float) -> np.ndarray:
    """ENU ``(..., 3)`` about (lat0, lon0, h0) -> ECEF."""
    p = np.asarray(pos_enu_m, dtype=float)
    x, y, z = pymap3d.enu2ecef(
        p[..., 0], p[..., 1], p[..., 2], lat0_rad, lon0_rad, h0_m, ell=_ELL, deg=False
    )
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1).astype(float)


def enu2ned(v_enu) -> np.ndarray:
    v = np.asarray(v_enu, dtype=float)
    return np.stack((v[..., 1], v[..., 0], -v[..., 2]), axis=-1)


def ned2enu(v_ned) -> np.ndarray:
    return enu2ned(v_ned)  # the swap is its own inverse


class LocalFrame:
    """A fixed ENU tangent frame; cheap repeated conversions with one cached rotation.

    ``ecef2enu``/``enu2ecef`` here are affine maps with ``R_enu2ecef`` from pymap3d, exact for
    the tangent plane (they agree with pymap3d's point transforms to round-off)."""

    __slots__ = ("lat0_rad", "lon0_rad", "h0_m", "origin_ecef_m", "R_enu2ecef")

    def __init__(self, lat0_rad: float, lon0_rad: float, h0_m: float = 0.0):
        self.lat0_rad = float(lat0_rad)
        self.lon0_rad = float(lon0_rad)
        self.h0_m = float(h0_m)
        self.origin_ecef_m = lla2ecef(lat0_rad, lon0_rad, h0_m)
        self.R_enu2ecef = R_enu2ecef(lat0_rad, lon0_rad)

    @classmethod
    def at_ecef(cls, pos_ecef_m) -> LocalFrame:
        lat, lon, h = ecef2lla(pos_ecef_m)
        return cls(float(lat), float(lon), float(h))

    def ecef2enu(self, pos_ecef_m) -> np.ndarray:
        return (np.asarray(pos_ecef_m, dtype=float) - self.origin_ecef_m) @ self.R_enu2ecef

    def enu2ecef(self, pos_enu_m) -> np.ndarray:
        return np.asarray(pos_enu_m, dtype=float) @ self.R_enu2ecef.T + self.origin_ecef_m

    def vec_ecef2enu(self, v_ecef) -> np.ndarray:
        return np.asarray(v_ecef, dtype=float) @ self.R_enu2ecef

    def vec_enu2ecef(self, v_enu) -> np.ndarray:
        return np.asarray(v_enu, dtype=float) @ self.R_enu2ecef.T


def los_enu(sat_pos_ecef_m, rx_pos_ecef_m) -> tuple[np.ndarray, np.ndarray]:
    """Unit line-of-sight vectors receiver->satellite in the receiver's ENU frame, and ranges.

    Returns ``(u_enu (N, 3), range_m (N,))``.  Geometry only (no Sagnac, no light time)."""
    rx = np.asarray(rx_pos_ecef_m, dtype=float)
    d = np.atleast_2d(np.asarray(sat_pos_ecef_m, dtype=float)) - rx
    rng = np.linalg.norm(d, axis=1)
    lat, lon, _ = ecef2lla(rx)
    u = (d / rng[:, None]) @ R_enu2ecef(float(lat), float(lon))
    return u, rng


def azel_from_enu(u_enu) -> tuple[np.ndarray, np.ndarray]:
    """(az_rad in [0, 2pi), el_rad) of ENU direction vectors ``(N, 3)``."""
    u = np.atleast_2d(np.asarray(u_enu, dtype=float))
    nrm = np.linalg.norm(u, axis=1)
    az = np.mod(np.arctan2(u[:, 0], u[:, 1]), 2 * np.pi)
    el = np.arcsin(np.clip(u[:, 2] / nrm, -1.0, 1.0))
    return az, el


def enu_from_azel(az_rad, el_rad) -> np.ndarray:
    """Unit ENU vectors ``(N, 3)`` from azimuth/elevation (radians)."""
    az = np.asarray(az_rad, dtype=float)
    el = np.asarray(el_rad, dtype=float)
    ce = np.cos(el)
    return np.stack((ce * np.sin(az), ce * np.cos(az), np.sin(el)), axis=-1)


def azel(sat_pos_ecef_m, rx_pos_ecef_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Azimuth and elevation (radians) of satellites seen from a receiver, and ranges (m)."""
    u, rng = los_enu(sat_pos_ecef_m, rx_pos_ecef_m)
    az, el = azel_from_enu(u)
    return az, el, rng
