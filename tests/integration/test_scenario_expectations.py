"""Each preset scenario's ``[expect]`` table holds: the GNSS-only navigator (no
UWB), run in-process on the table's runs (8 usable seeds x 300 s), gives a pooled 3D RMS
inside the stated band, on the sky the band was derived for (its RMS PDOP inside the
stated one), and the formula of sitl_sim/expect.py on that sky lies inside the band too."""

import math

import numpy as np
import pytest

from coopnav_mav.core.types import NavSolution
from sitl_sim import expect
from sitl_sim.scenario import PRESETS

from testkit import flight, nav_config


def _squared_errors(sc, d) -> list[float]:
    """|truth - estimate|^2 (m^2) at each of the UAV's GNSS epochs once the filter runs."""
    nav, epochs = flight(nav_config(sc, use_uwb=False))
    out = []
    for ep, truth in epochs(d.events()):
        sol = next((o for o in ep.outputs if type(o) is NavSolution), None)
        if sol is not None:
            out.append(float(np.sum((truth.pos_ecef_m - sol.pos_ecef_m) ** 2)))
    assert nav.counters["uwb_used"] == 0 and nav.counters["code_used"] > 0
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", PRESETS)
def test_gnss_only_rms_is_what_the_scenario_says(name):
    runs = list(expect.expectation_runs(name))
    sc0 = runs[0][0]
    ex = sc0.expect
    assert len(runs) == ex.runs and all(sc.duration_s == ex.duration_s for sc, _ in runs)
    pdop_rms, el_med = expect.sky_statistics([d for _, d in runs])
    lo, hi = ex.pdop_rms
    assert lo <= pdop_rms <= hi, f"{name}: PDOP_rms {pdop_rms:.3f} not in {ex.pdop_rms}"
    formula = expect.expected_rms_3d_m(sc0.uav_gnss, pdop_rms, el_med, ex.duration_s, sc0.gnss_hz)
    se = [x for sc, d in runs for x in _squared_errors(sc, d)]
    assert len(se) >= 0.9 * ex.runs * ex.duration_s * sc0.gnss_hz  # it starts at once
    rms = math.sqrt(float(np.mean(se)))
    lo, hi = ex.gnss_only_rms_3d_m
    seeds = [sc.seed for sc, _ in runs]
    msg = f"{name} seeds {seeds}: RMS {rms:.2f} m, formula {formula:.2f} m, band {lo}-{hi} m"
    assert lo <= formula <= hi, msg
    assert lo <= rms <= hi, msg
