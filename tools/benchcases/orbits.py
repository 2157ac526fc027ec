"""Orbit benchmark cases: nominal-constellation state evaluation and the light-time solve."""

from __future__ import annotations

import numpy as np

from coopnav_mav.core.orbits import NominalConstellation, transmit_states

_T_GPS_S = 2200 * 604800.0 + 300000.0
_RX_ECEF_M = np.array([-2696236.766, -4297680.734, 3852385.341])  # Mountain View


def _nominal_states():
    src = NominalConstellation(("G", "E", "R", "C"))
    return lambda: src.states(_T_GPS_S)


def _nominal_transmit():
    src = NominalConstellation(("G", "E", "R", "C"))
    return lambda: transmit_states(src, _RX_ECEF_M, _T_GPS_S)


CASES = {
    "orbits_nominal_gnss_96": _nominal_states,
    "orbits_transmit_nominal_gnss_96": _nominal_transmit,
}
