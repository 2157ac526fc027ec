"""Monte-Carlo draws of origin and time, as the paper randomises its SatNav runs.

Origin: latitude uniform in ``[-LAT_MAX, LAT_MAX]`` (populated latitudes), longitude uniform,
ellipsoidal height uniform in ``[0, 500] m``.  Time: uniform over one GPS week starting at
``REF_WEEK`` (any week works with the nominal constellations; with a navigation file, draw
inside its coverage instead with :func:`draw_time_in`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.gnss_time import SECONDS_PER_WEEK

LAT_MAX_RAD = np.radians(60.0)
REF_WEEK = 2200  # 2022-03-13


@dataclass(frozen=True, slots=True)
class OriginTime:
    lat_rad: float
    lon_rad: float
    h_m: float
    t_gps_s: float


def draw_origin_time(rng: np.random.Generator) -> OriginTime:
    lat = float(rng.uniform(-LAT_MAX_RAD, LAT_MAX_RAD))
    lon = float(rng.uniform(-np.pi, np.pi))
    h = float(rng.uniform(0.0, 500.0))
    t = float(REF_WEEK * SECONDS_PER_WEEK + rng.uniform(0.0, SECONDS_PER_WEEK))
    return OriginTime(lat, lon, h, t)


def draw_time_in(rng: np.random.Generator, t0_gps_s: float, t1_gps_s: float) -> float:
    return float(rng.uniform(t0_gps_s, t1_gps_s))
