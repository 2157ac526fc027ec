"""While the start-up is ambiguous the navigator reports its hypotheses' mixture.

The GPS building's seed 3 has three satellites for its first 200 s: the start-up solution
(three satellites and a range) has two roots about 130 m apart, both followed until the
data rule one out.  Reported as the best-scoring one alone, the position jumped between
them as their scores traded places (16 of the first 22 epochs on the wrong root, NEES 45).
"""

import numpy as np
import pytest

from coopnav_mav.core.nav.hypotheses import MIXED
from coopnav_mav.core.process import POS
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate

from testkit import flight, nav_config

NEES_P99_3DOF = 11.34


@pytest.fixture(scope="module")
def ambiguous_epochs():
    """``(nav state checks, nees)`` for every epoch of the first 60 s of building seed 3."""
    sc = load_scenario("building", seed=3, duration_s=60.0)
    nav, epochs = flight(nav_config(sc))
    rows = []
    for _, truth in epochs(generate(sc, 3, 60.0).events()):
        if not nav.initialised:
            continue
        s = nav.snapshot()
        e = truth.pos_ecef_m - s.pos_ecef_m
        hyps = []  # each hypothesis on its spheres: its reported position and covariance
        for h in nav.hypotheses:
            dx, P, _ = h.on_spheres()
            hyps.append((h.fs.motion.pos() + dx[POS], P, h.reported(dx)))
        rows.append(
            dict(
                snap=s,
                w=nav.hypothesis_weights(),
                hyps=hyps,
                nees=float(e @ np.linalg.solve(s.P[POS, POS], e)),
                position=nav.position(),
                pos_cov=nav.pos_cov_ecef(),
            )
        )
    return rows


def test_the_start_is_ambiguous_for_a_while(ambiguous_epochs):
    n_amb = sum(len(r["hyps"]) > 1 for r in ambiguous_epochs)
    assert n_amb >= 10, n_amb


def test_reported_position_is_the_mixture_mean_and_covers_its_covariance(ambiguous_epochs):
    for r in ambiguous_epochs:
        s, w, hyps = r["snap"], r["w"], r["hyps"]
        assert w.shape == (len(hyps),)
        np.testing.assert_allclose(w.sum(), 1.0, rtol=0, atol=1e-12)
        X = np.array([x for _, _, x in hyps])  # velocity, position, clock bias and drift
        mean = w @ X
        np.testing.assert_allclose(s.pos_ecef_m, mean[3:6], rtol=0, atol=1e-6)
        np.testing.assert_allclose(s.vel_ecef_mps, mean[:3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.clock_bias_m, mean[6], rtol=0, atol=1e-6)
        np.testing.assert_allclose(r["position"], mean[3:6], rtol=0, atol=1e-6)
        mix = sum(
            wi * (P[np.ix_(MIXED, MIXED)] + np.outer(x - mean, x - mean))
            for wi, (_, P, x) in zip(w, hyps, strict=True)
        )
        P_rep = s.P[np.ix_(MIXED, MIXED)]
        np.testing.assert_allclose(r["pos_cov"], s.P[POS, POS], rtol=0, atol=1e-9)
        # covers the mixture and the running filter's own covariance
        assert np.linalg.eigvalsh(P_rep - mix).min() >= -1e-6
        assert np.linalg.eigvalsh(P_rep - hyps[0][1][np.ix_(MIXED, MIXED)]).min() >= -1e-6
        # the rest of P is the running filter's
        P_run = hyps[0][1].copy()
        P_run[np.ix_(MIXED, MIXED)] = P_rep
        np.testing.assert_allclose(s.P, P_run, rtol=0, atol=1e-9)
        if len(hyps) == 1:
            np.testing.assert_allclose(s.pos_ecef_m, hyps[0][0], rtol=0, atol=0)


def test_mixture_is_consistent_where_the_best_alone_was_not(ambiguous_epochs):
    nees = np.array([r["nees"] for r in ambiguous_epochs if len(r["hyps"]) > 1])
    # the best alone: NEES about 45 on the 16 epochs it sat on the wrong root
    assert np.all(nees < NEES_P99_3DOF), np.round(nees, 1)


def test_the_mode_is_the_running_hypothesis_alone(ambiguous_epochs):
    """What the planner plans for (``NavSnapshot.pos_mode``): one Gaussian, not the mixture."""
    for r in ambiguous_epochs:
        s, hyps = r["snap"], r["hyps"]
        pos, cov = s.pos_mode
        np.testing.assert_allclose(pos, hyps[0][0], rtol=0, atol=1e-6)
        # the running hypothesis' covariance, whatever the ENU axes' 1e-5 rad tilt
        np.testing.assert_allclose(np.trace(cov), np.trace(hyps[0][1][POS, POS]), rtol=1e-9)
        if len(hyps) == 1:
            assert s.pos_mode_ecef_m is None
            assert pos is s.pos_ecef_m and cov is s.pos_cov_enu_m2
        else:
            assert np.trace(s.pos_cov_enu_m2) >= np.trace(cov) - 1e-6
