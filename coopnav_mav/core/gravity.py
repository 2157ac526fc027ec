"""Earth gravity in ECEF: the one model the simulator's IMU and the filter's INS share.

Gravitational acceleration with the J2 term (Groves 2013, eq. 2.142), WGS-84 constants::

    gamma(r) = -mu/|r|^3 * ( r + 1.5 J2 (R0/|r|)^2 * [ (1 - 5 z^2/|r|^2) x,
                                                       (1 - 5 z^2/|r|^2) y,
                                                       (3 - 5 z^2/|r|^2) z ] )

Gravity (what a plumb line feels in the rotating Earth frame, Groves eq. 2.133) adds the
centrifugal term of the Earth's rotation::

    g(r) = gamma(r) - Omega_ie Omega_ie r = gamma(r) + omega_ie^2 [x, y, 0]

so that the ECEF navigation equation reads ``dv/dt = f + g(r) - 2 Omega_ie v`` (Groves 5.36)
and a simulator forms specific force as ``f = a - g(r) + 2 Omega_ie v``.  At the surface the
J2 model differs from Somigliana normal gravity by < 1.5e-4 m/s^2 (the neglected higher
zonal terms; largest at the poles), which is irrelevant as long as simulator and filter use
this same function.

Written by hand (no library ships a vectorised Groves J2 field) and vectorised over
``(..., 3)``.
"""

from __future__ import annotations

import numpy as np

from coopnav_mav.core.frames import OMEGA_E_RPS

MU_M3PS2 = 3.986004418e14
"""WGS-84 Earth gravitational constant (with atmosphere)."""
J2 = 1.082627e-3
"""WGS-84 second zonal harmonic (Groves 2.139)."""
R0_M = 6_378_137.0
"""WGS-84 equatorial radius."""
OMEGA_IE_RPS = OMEGA_E_RPS
"""Earth rotation rate, the one ``core.frames`` uses everywhere (IS-GPS-200 value); the IMU
simulator's Earth-rate and Coriolis terms use it too."""


def gravitation_ecef(r_ecef_m) -> np.ndarray:
    """Gravitational acceleration ``gamma`` (m/s^2, ECEF) at ECEF positions ``(..., 3)``."""
    r = np.asarray(r_ecef_m, dtype=float)
    return np.stack(_gravitation(r[..., 0], r[..., 1], r[..., 2]), axis=-1)


def _gravitation(x, y, z):
    """``gamma``'s components at components ``x, y, z``: arrays, or floats for one point
    (:func:`gravity_xyz`), the same operations in the same order either way."""
    r2 = x * x + y * y + z * z
    rn = np.sqrt(r2)
    k = 1.5 * J2 * R0_M * R0_M / r2
    zz = 5.0 * z * z / r2
    s = -MU_M3PS2 / (r2 * rn)
    gx = s * x * (1.0 + k * (1.0 - zz))
    gy = s * y * (1.0 + k * (1.0 - zz))
    gz = s * z * (1.0 + k * (3.0 - zz))
    return gx, gy, gz


def gravity_ecef(r_ecef_m) -> np.ndarray:
    """Gravity ``g = gamma + omega_ie^2 [x, y, 0]`` (m/s^2, ECEF) at ECEF positions."""
    r = np.asarray(r_ecef_m, dtype=float)
    g = gravitation_ecef(r)
    w2 = OMEGA_IE_RPS * OMEGA_IE_RPS
    g[..., 0] += w2 * r[..., 0]
    g[..., 1] += w2 * r[..., 1]
    return g


def gravity_xyz(x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`gravity_ecef` at one point given as floats, as floats: the same numbers
    without numpy's per-call cost (the INS evaluates it ten times a second)."""
    gx, gy, gz = _gravitation(x, y, z)
    w2 = OMEGA_IE_RPS * OMEGA_IE_RPS
    return float(gx + w2 * x), float(gy + w2 * y), float(gz)
