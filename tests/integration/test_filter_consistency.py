"""Two-sided consistency over seeded Monte Carlo runs: the reported position covariance
against the true error, too cautious failing as surely as too confident.

Per scenario, six seeds of 120 s with the filter's *mismatched* noise models (each of the
multipath sigma and time constant, the orbit error and the UWB noise off by a seeded factor
in [1/2, 2]: what a real filter knows) and the UGV parked, scored by
:func:`coopnav_mav.core.consistency.summary` at the end of every epoch:

* the ANEES (the runs' mean NEES at each epoch, averaged over the epochs) inside the
  two-sided 95 % chi-square band of six runs, ``[chi2_18(0.025), chi2_18(0.975)] / 6``;
* each tail -- epochs with a NEES below chi2_3(0.005) (a sigma far too large for the error)
  or above chi2_3(0.995) (far too small) -- at most 5 % of the epochs (0.5 % each for a
  consistent filter; six runs whose errors are correlated over minutes hold few
  independent samples);
* every run's ``mean |e|^2 / mean tr(P)`` within a factor of ten of one, and their median
  within ``[1/3, 3]``.
"""

import numpy as np
import pytest

from coopnav_mav.core import consistency
from coopnav_mav.core.process import POS
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate

from testkit import flight, nav_config

pytestmark = pytest.mark.integration
SEEDS = range(6)
DURATION_S = 120.0
MAX_TAIL = 0.05


def run(name: str, seed: int) -> tuple:
    """``(epoch_seq, nees, err_enu_m, tr P)`` of one run (consistency.summary's input)."""
    sc = load_scenario(name, seed=seed, duration_s=DURATION_S)
    nav, epochs = flight(nav_config(sc, "mismatched", seed))
    rows = []
    for ep, truth in epochs(generate(sc, seed, DURATION_S).events()):
        if nav.initialised:
            s = nav.snapshot()
            e = truth.pos_ecef_m - s.pos_ecef_m
            P = s.P[POS, POS]
            rows.append((ep.end.epoch_seq, e @ np.linalg.solve(P, e), sc.frame.vec_ecef2enu(e),
                         np.trace(P)))  # fmt: skip
    seq, nees, err, tr = zip(*rows, strict=True)
    return np.array(seq), np.array(nees), np.array(err), np.array(tr)


@pytest.mark.parametrize("name", ["open-sky", "urban-canyon", "building"])
def test_the_reported_covariance_is_neither_too_small_nor_too_large(name):
    runs = [run(name, s) for s in SEEDS]
    assert all(r[0].size >= DURATION_S - 2 for r in runs)  # a solution from the first epochs
    f = consistency.summary(runs)
    lo, hi = f["anees_band"]
    assert lo <= f["anees"] <= hi, f"{name}: ANEES {f['anees']:.2f} outside [{lo:.2f}, {hi:.2f}]"
    assert f["tail_low"] <= MAX_TAIL and f["tail_high"] <= MAX_TAIL, f
    ratios = [consistency.nees_ratio(e, t) for _, _, e, t in runs]
    assert all(0.1 <= r <= 10.0 for r in ratios), np.round(ratios, 2)
    assert 1 / 3 <= f["nees_ratio_median"] <= 3.0, f
