"""Simulator benchmark: a whole 600 s flight generated in one vectorised pass.

``sim_generate_600s``: the default ``urban-canyon`` scenario (GPS, 100 Hz IMU, 1 Hz GNSS for
the UAV and the UGV, UWB each epoch): 60,000 IMU samples and 600 GNSS epochs per receiver,
with truth, standalone fixes and per-term errors.  Target: <= 1 s median."""

from __future__ import annotations

from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate


def _generate_600s():
    sc = load_scenario("urban-canyon", seed=0, duration_s=600.0)
    return lambda: generate(sc, 0, 600.0)


CASES = {"sim_generate_600s": _generate_600s}
REPEATS = {"sim_generate_600s": 7}
