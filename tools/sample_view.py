"""A fully filled dashboard view for the renderer's tests, its benchmark and examples: test
and tool code, never the flight path's."""

from __future__ import annotations

import math

from coopnav_mav.ui.view import (
    HISTORY_LEN,
    NAN,
    SAT_GATED,
    SAT_UNUSED,
    SAT_USED,
    DashboardView,
    DopView,
    HealthView,
    LinkView,
    SatView,
    UavView,
    UgvView,
    UwbView,
)


def example_view() -> DashboardView:
    """A fully filled view (a UAV against a building, the UGV on its way to the target):
    the renderer's test fixture, its benchmark input and an example for the app."""
    sats = tuple(
        SatView(
            sat_id=f"G{prn:02d}",
            az_deg=(37.0 * i) % 360.0,
            el_deg=10.0 + (53.0 * i) % 80.0,
            cn0_dbhz=32.0 + (7 * i) % 17,
            state=(SAT_USED, SAT_USED, SAT_GATED, SAT_UNUSED)[i % 4],
            code_test_ratio=(0.05 * (i + 1), 0.3, 2.7, NAN)[i % 4],
        )
        for i, prn in enumerate((2, 5, 6, 9, 12, 13, 17, 19, 20, 25, 28, 29))
    )
    path = tuple((100.0 - 0.3 * k, -40.0 + 0.6 * k, -30.0) for k in range(0, 100, 2))
    gnss = tuple(9.0 + 0.03 * k for k in range(HISTORY_LEN))
    aug = tuple(p * (1.0 - 0.01 * k) for k, p in enumerate(gnss))
    return DashboardView(
        t_gps_s=1_400_000_123.0,
        elapsed_s=31.0,
        flight_s=123.0,
        site="building at West Virginia University, Morgantown, WV",
        status="running: UGV to the regional target",
        strategy="regional",
        keepout_radius_m=70.0,
        uav=UavView(
            lat_deg=39.6301234,
            lon_deg=-79.9554321,
            h_m=312.45,
            pos_enu_m=(1.25, -2.5, 30.1),
            vel_enu_mps=(0.52, -0.31, 0.02),
            sigma_enu_m=(0.42, 0.37, 1.12),
            err_enu_m=(0.31, -0.22, 0.95),
        ),
        dop=DopView(
            pdop_gnss=gnss[-1], pdop_aug=aug[-1], pdop_gnss_history=gnss, pdop_aug_history=aug
        ),
        sats=sats,
        uwb=UwbView(range_m=78.31, residual_m=0.034, test_ratio=0.42, used=120, rejected=3),
        ugv=UgvView(
            pos_enu_m=path[-1],
            target_enu_m=(30.0, 75.0, -30.0),
            mode="GUIDED",
            armed=True,
            keepout_clearance_m=math.hypot(path[-1][0] - 1.25, path[-1][1] + 2.5) - 70.0,
            path_enu_m=path,
        ),
        links=(
            LinkView("UAV", rate_hz=131.0, last_seen_age_s=0.01, bad=2, lost=0),
            LinkView("UGV", rate_hz=5.0, last_seen_age_s=0.4, bad=0, lost=1),
        ),
        health=HealthView(initialised=True, uwb_active=True),
    )
