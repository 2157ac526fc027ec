"""Navigation-filter benchmark cases.

* ``filter_update_n40``: one gated Joseph update of :func:`coopnav_mav.core.ekf.joseph_update`
  with the paper's state (18 core + 22 float ambiguities = 40) and 45 measurements
  (22 pseudoranges, 22 carrier phases, 1 UWB range), ``H`` shaped like the navigator's.
* ``filterpy_update_n40``: filterpy's ``ExtendedKalmanFilter.update`` on the same inputs
  (the baseline; goal: ours <= 0.8x).
* ``filter_600s_inprocess``: a 600 s urban-canyon flight (IMU 100 Hz, GNSS/UWB 1 Hz; events
  generated untimed) through a fresh companion feed (:mod:`coopnav_mav.core.feed`: the
  epoch assembler, the companion with its UGV parked, the navigator; goal: <= 3 s, i.e.
  >= 200x real time).
* ``filter_600s_differential``: the same flight with the differential filter
  (``NavConfig.differential = "auto"``: double differences with the UGV's raw GNSS, the
  range on the relative vector, integer ambiguities; goal: <= 2x the single filter's time).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from coopnav_mav.core.ekf import CHI2_1DOF_P999, joseph_update
from coopnav_mav.core.nav.config import NavConfig

N_SATS = 22
N_STATES = 18 + N_SATS
N_MEAS = 2 * N_SATS + 1


def update_inputs(seed: int = 0):
    """``(P, H, y, r, cols)`` of a navigator-like GNSS + UWB update (deterministic)."""
    rng = np.random.default_rng(seed)
    n, m, s = N_STATES, N_MEAS, N_SATS
    A = rng.normal(size=(n, n)) * np.r_[np.full(18, 0.3), np.full(s, 3.0)]
    P = A @ A.T / n + np.diag(np.r_[np.full(18, 0.01), np.full(s, 1.0)])
    u = rng.normal(size=(s, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    mapping = rng.uniform(1.0, 3.0, s)
    H = np.zeros((m, n))
    for block in (slice(0, s), slice(s, 2 * s)):
        H[block, 6:9] = -u
        H[block, 15] = 1.0
        H[block, 17] = mapping
    H[s + np.arange(s), 18 + np.arange(s)] = 1.0
    H[-1, 6:9] = u[0]
    y = rng.normal(size=m) * np.r_[np.full(s, 1.0), np.full(s, 0.05), [0.05]]
    r = np.r_[np.full(s, 0.25), np.full(s, 1e-5), [0.0025]]
    cols = np.r_[[6, 7, 8, 15, 17], np.arange(18, n)]
    return P, H, y, r, cols


def _ours():
    P, H, y, r, cols = update_inputs()
    return lambda: joseph_update(P, H, y, r, CHI2_1DOF_P999, cols)


def _filterpy():
    P, H, y, r, _ = update_inputs()
    ekf = ExtendedKalmanFilter(dim_x=N_STATES, dim_z=N_MEAS)
    R = np.diag(r)
    z = y.reshape(-1, 1)
    x0 = np.zeros((N_STATES, 1))
    zero = np.zeros((N_MEAS, 1))

    def run():
        ekf.x = x0
        ekf.P = P  # filterpy assigns a new P; the input array is not modified
        ekf.update(z, lambda x: H, lambda x: zero, R=R)

    return run


def _flight(differential: str = "off"):
    from coopnav_mav.core.companion import CompanionConfig
    from coopnav_mav.core.feed import CompanionFeed, drive, instants
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import generate

    sc = load_scenario("urban-canyon", seed=2, duration_s=600.0)
    events = list(instants(generate(sc, 2, 600.0).events()))
    nav = NavConfig(imu=sc.imu, clock=sc.clock, gnss=sc.uav_gnss, uwb=sc.uwb, ugv_gnss=sc.ugv_gnss,
                    differential=differential)  # fmt: skip
    cfg = CompanionConfig(nav=nav, ugv_role="parked")

    def run():
        feed = CompanionFeed(cfg, record=False)
        for _ in drive(feed, events):
            pass
        return feed.companion.nav

    return run


CASES = {
    "filter_update_n40": _ours,
    "filterpy_update_n40": _filterpy,
    "filter_600s_inprocess": _flight,
    "filter_600s_differential": lambda: _flight("auto"),
}
REPEATS = {"filter_600s_inprocess": 3, "filter_600s_differential": 3}
