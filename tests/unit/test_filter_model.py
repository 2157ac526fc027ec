"""The filter's own noise models (coopnav_tools.filter_model): matched is the scenario's,
nominal the filter's defaults, mismatched the scenario's each off by a seeded factor in
[1/2, 2] that does not touch the simulator's numbers."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav_mav import cli
from coopnav_mav.core.nav.config import NavConfig
from coopnav_tools import filter_model as fm
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate


@pytest.fixture(scope="module")
def canyon():
    return load_scenario("urban-canyon", seed=3, duration_s=10.0)


def test_matched_is_the_scenarios_and_nominal_the_filters_own(canyon):
    m = fm.nav_config(canyon, "matched", 3)
    assert (m.gnss, m.ugv_gnss, m.uwb) == (canyon.uav_gnss, canyon.ugv_gnss, canyon.uwb)
    n = fm.nav_config(canyon, "nominal", 3, use_uwb=False)
    d = NavConfig()
    assert (n.gnss, n.ugv_gnss, n.uwb, n.use_uwb) == (d.gnss, d.ugv_gnss, d.uwb, False)
    assert (n.imu, n.clock) == (canyon.imu, canyon.clock)  # datasheet values: the scenario's


def test_mismatched_scales_each_named_model_by_its_seeded_factor(canyon):
    f = fm.factors(3)
    assert set(f) == set(fm.FACTOR_NAMES)
    assert all(0.5 <= v <= 2.0 for v in f.values())
    assert fm.factors(3) == f and fm.factors(4) != f  # seeded, per run
    c = fm.nav_config(canyon, "mismatched", 3)
    g, s = c.gnss, canyon.uav_gnss
    assert g.mp_sigma_m == pytest.approx(s.mp_sigma_m * f["uav_mp_sigma"], rel=1e-12)
    assert g.mp_phase_sigma_m == pytest.approx(s.mp_phase_sigma_m * f["uav_mp_sigma"], rel=1e-12)
    assert g.mp_tau_s == pytest.approx(s.mp_tau_s * f["uav_mp_tau"], rel=1e-12)
    assert g.sisre_m == pytest.approx(s.sisre_m * f["orbit"], rel=1e-12)
    u, su = c.ugv_gnss, canyon.ugv_gnss
    assert u.mp_sigma_m == pytest.approx(su.mp_sigma_m * f["ugv_mp_sigma"], rel=1e-12)
    assert u.mp_tau_s == pytest.approx(su.mp_tau_s * f["ugv_mp_tau"], rel=1e-12)
    assert u.sisre_m == pytest.approx(su.sisre_m * f["orbit"], rel=1e-12)  # the same orbits
    assert c.uwb.filter_sigma_m == pytest.approx(canyon.uwb.filter_sigma_m * f["uwb_noise"])
    # what is not named stays the scenario's
    assert (g.code_sigma_m, g.phase_sigma_m, g.mp_el_model) == (
        s.code_sigma_m, s.phase_sigma_m, s.mp_el_model)  # fmt: skip


def test_the_factors_are_log_uniform_over_seeds():
    """``log2`` of every factor uniform on ``[-1, 1]``: mean 0 and variance 1/3 over many
    seeds (a Kolmogorov-Smirnov test against the uniform)."""
    from scipy.stats import kstest

    e = np.log2([[fm.factors(s)[k] for k in fm.FACTOR_NAMES] for s in range(400)])
    assert kstest(e.ravel(), "uniform", args=(-1.0, 2.0)).pvalue > 0.01
    assert abs(np.corrcoef(e.T)[np.triu_indices(len(fm.FACTOR_NAMES), 1)]).max() < 0.2


def test_the_simulators_numbers_do_not_depend_on_the_filter_model(canyon):
    a = generate(canyon, 3, 10.0).arrays
    fm.factors(3)  # drawing the factors touches no simulator stream
    b = generate(canyon, 3, 10.0).arrays
    np.testing.assert_array_equal(a["gnss.uav.pseudorange_m"], b["gnss.uav.pseudorange_m"])
    np.testing.assert_array_equal(a["uwb.range_m"], b["uwb.range_m"])


def test_an_unknown_model_is_refused(canyon, capsys):
    with pytest.raises(ValueError, match="filter model"):
        fm.nav_config(canyon, "truth", 0)
    with pytest.raises(SystemExit) as ex:
        cli.main(["experiment", "uwb-gain", "--filter-model", "truth"])
    assert ex.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--filter-model" in err[0], err
