"""Consistency: position NEES averaged over 20 seeded runs stays in the 95 % chi-square band.

Each run is a fresh seed of the scenario (origin, time, street heading, errors), with the
default configuration (UWB on).  Runs whose street leaves fewer than 4 satellites for the
whole flight never start (the filter waits for a fix) and are replaced by the next seed;
the count of such seeds is checked to stay modest.  With N runs the average of N
chi-square(3) NEES values is chi-square(3N)/N."""

import numpy as np
import pytest
from scipy.stats import chi2

from coopnav_mav.core.navigator import Navigator
from coopnav_mav.core.types import GnssEpoch, Truth
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate

from testkit import nav_config

N_RUNS = 20
DURATION_S = 150.0
MAX_SEEDS = 40


def nees_run(name: str, seed: int) -> np.ndarray | None:
    sc = load_scenario(name, seed=seed, duration_s=DURATION_S)
    nav = Navigator(nav_config(sc))
    out = np.full(int(DURATION_S), np.nan)
    truth = None
    for ev in generate(sc, seed, DURATION_S).events():
        if isinstance(ev, Truth) and ev.vehicle == "uav":
            truth = ev
        nav.on_event(ev)
        if isinstance(ev, GnssEpoch) and ev.receiver == "uav" and nav.initialised:
            s = nav.snapshot()
            e = truth.pos_ecef_m - s.pos_ecef_m
            out[ev.seq] = e @ np.linalg.solve(s.P[6:9, 6:9], e)
    return out if np.isfinite(out[0]) else None


@pytest.mark.slow
@pytest.mark.parametrize("name", ["open-sky", "urban-canyon"])
def test_position_nees_inside_95pc_band(name):
    runs, skipped = [], 0
    for seed in range(MAX_SEEDS):
        r = nees_run(name, seed)
        if r is None:
            skipped += 1
            continue
        runs.append(r)
        if len(runs) == N_RUNS:
            break
    assert len(runs) == N_RUNS and skipped <= N_RUNS // 2
    avg = np.mean(runs, axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * N_RUNS) / N_RUNS
    inside = np.mean((avg >= lo) & (avg <= hi))
    assert inside >= 0.9, (
        f"{name}: NEES inside the band on {inside:.0%} of epochs, mean {avg.mean():.2f}"
    )
