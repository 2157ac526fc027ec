"""GPS_INPUT: the companion's solution as a GPS for the autopilot (ArduPilot ``GPS_TYPE`` 14,
"MAV"), one message per GNSS epoch (``coopnav run --inject-gps-input``).

Mapping from a :class:`~coopnav_mav.core.types.NavSolution`:

* ``lat``/``lon`` (degE7) and ``alt`` (m) of the position -- ``alt`` is the ellipsoidal
  height, as every MAVLink altitude coopnav writes (no geoid model is used anywhere; set the
  autopilot's altitude source accordingly);
* ``vn``/``ve``/``vd`` the velocity in NED (m/s);
* ``horiz_accuracy`` the larger horizontal 1-sigma of the ENU covariance, ``vert_accuracy``
  the vertical 1-sigma (m); ``speed_accuracy`` is not known (ignored by flag);
* HDOP/VDOP are not separately known (ignored by flag); ``satellites_visible`` the
  satellites fused this epoch; ``fix_type`` 3 (3D) -- a solution that is not good enough
  to fly on is not sent at all (:func:`usable`);
* ``time_week``/``time_week_ms`` the GPS week and time of week, ``time_usec`` UNIX us.
"""

from __future__ import annotations

import math

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.gnss_time import week_tow
from coopnav_mav.core.types import NavSolution
from coopnav_mav.link.convert import e7, geodetic, unix_us_from_gps

FIX_3D = 3
IGNORE_HDOP = 2
IGNORE_VDOP = 4
IGNORE_SPEED_ACCURACY = 32
IGNORE_FLAGS = IGNORE_HDOP | IGNORE_VDOP | IGNORE_SPEED_ACCURACY


def usable(sol: NavSolution) -> bool:
    """Good enough to hand to an autopilot as a GPS: initialised, not degraded, finite."""
    h = NavHealth(sol.health)
    return (
        bool(h & NavHealth.INITIALISED)
        and not h & NavHealth.DEGRADED
        and bool(np.all(np.isfinite(sol.pos_ecef_m)))
        and bool(np.all(np.isfinite(sol.vel_ecef_mps)))
    )


def gps_input_message(m, sol: NavSolution, gps_id: int = 0):
    """The pymavlink GPS_INPUT message (dialect module ``m``) of one solution."""
    lat, lon, h = geodetic(sol.pos_ecef_m)
    vn, ve, vd = (frames.R_ned2ecef(lat, lon).T @ np.asarray(sol.vel_ecef_mps, float)).tolist()
    cov = np.asarray(sol.pos_cov_enu_m2, dtype=float)
    var = np.clip(np.diag(cov), 0.0, None)
    week, tow = week_tow(sol.t_gps_s)
    return m.MAVLink_gps_input_message(
        unix_us_from_gps(sol.t_gps_s),
        gps_id,
        IGNORE_FLAGS,
        int(round(tow * 1000.0)),
        int(week),
        FIX_3D,
        e7(lat),
        e7(lon),
        float(h),
        0.0,
        0.0,
        float(vn),
        float(ve),
        float(vd),
        0.0,
        float(math.sqrt(max(var[0], var[1]))),
        float(math.sqrt(var[2])),
        min(int(sol.num_sats_used), 255),
        0,
    )
