"""The GNSS-only accuracy a scenario should give: the formula behind a scenario's
``[expect]`` table (:class:`~sitl_sim.scenario.ExpectSpec`).

Model.  With range errors independent across satellites, of zero mean and one variance
``URE^2``, a least-squares position errs in 3D by ``PDOP * URE`` RMS.  The GNSS-only
navigator (code and carrier, per-satellite multipath and orbit states) sees per satellite:

* the broadcast orbit and clock error, periods of 6 h and more: constant over a run and not
  averaged by any filter: ``SISRE^2`` (:attr:`GnssNoiseSpec.sisre_m`);
* code multipath, first-order Gauss-Markov of sigma ``sigma_mp m(el)`` (``m`` the
  elevation model, :func:`~coopnav_mav.core.sensor_specs.multipath_scale`) and time
  constant ``tau``.  The carrier carries the range from epoch to epoch (its own multipath
  is a centimetre), so what is left of the code multipath in the position is the error of
  each satellite's estimated code-minus-carrier offset: a constant in Ornstein-Uhlenbeck
  noise, whose best linear unbiased estimate from ``t`` seconds has variance
  ``sigma^2 / (1 + t / (2 tau))`` (the end points and the integral of the samples).  The
  run's RMS averages it over ``t`` in ``[0, T]``: ``sigma^2 F(T / tau)`` with
  ``F(x) = (2 / x) ln(1 + x / 2)`` -- ``T / tau`` is the number of correlation times in the
  run; the end-of-run value ``1 / (1 + x / 2)`` is lower, and a run's average is what a
  pooled RMS measures;
* white code noise ``sigma_c``: ``sigma_c^2 / (k + 1)`` after ``k`` epochs, on average
  ``ln(1 + n) / n`` over ``n = T f`` epochs (negligible after a few seconds).

so::

    RMS_3D = PDOP_rms * sqrt(SISRE^2 + (sigma_mp m(el_med))^2 F(T / tau)
                             + sigma_c^2 ln(1 + n) / n)

``PDOP_rms`` is the RMS over the runs' epochs (with four or more satellites) because a
pooled mean square is the mean of ``PDOP_k^2 URE^2`` (the median PDOP, lower in a skewed
sky, under-predicts it); ``el_med`` the median elevation of the observations.  It is
conservative by 10-15 % on average (measured, see the scenario files): with more than four
satellites the carrier also sees the slow change of the geometry, which the per-satellite
average leaves out.

Runs: the first ``runs`` seeds from 0 whose sky is usable -- median PDOP over the run at
most ``max_pdop``, an epoch with fewer than four satellites counting as infinite -- so
that the figure describes navigation, not the chance of a degenerate sky (with GPS alone a
GNSS-only filter cannot even start in some building runs).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core.dop import COND_MAX
from coopnav_mav.core.sensor_specs import GnssNoiseSpec, multipath_scale
from sitl_sim.dataset import Dataset
from sitl_sim.scenario import Scenario, load_scenario
from sitl_sim.world import generate

MAX_SEEDS_PER_RUN = 8  # give up after runs * this many seeds without enough usable skies


def run_average_gm(x: float) -> float:
    """``F(x) = (2 / x) ln(1 + x / 2)``: the run average of the OU mean estimate's variance
    ``1 / (1 + t / (2 tau))`` over ``t`` in ``[0, x tau]`` (1 for ``x = 0``)."""
    return 1.0 if x <= 0.0 else 2.0 / x * math.log1p(x / 2.0)


def ure_eff_m(spec: GnssNoiseSpec, el_rad: float, duration_s: float, rate_hz: float) -> float:
    """The run's effective user range error (m) of the module's formula."""
    mp = spec.mp_sigma_m * float(multipath_scale(spec.mp_el_model, el_rad))
    n = max(duration_s * rate_hz, 1.0)
    return math.sqrt(
        spec.sisre_m**2
        + mp * mp * run_average_gm(duration_s / spec.mp_tau_s)
        + spec.code_sigma_m**2 * math.log1p(n) / n
    )


def expected_rms_3d_m(
    spec: GnssNoiseSpec, pdop_rms: float, el_rad: float, duration_s: float, rate_hz: float
) -> float:
    """``PDOP_rms * URE_eff``: the pooled GNSS-only 3D RMS (m) of the module's formula."""
    return pdop_rms * ure_eff_m(spec, el_rad, duration_s, rate_hz)


def epoch_pdop(d: Dataset, vehicle: str = "uav") -> np.ndarray:
    """(E,) PDOP of each epoch's tracked satellites (one clock, as the filter has; inf with
    fewer than four satellites or a singular geometry), vectorised over epochs."""
    g = d.section(f"gnss.{vehicle}")
    n_per = np.diff(g["start"])
    E = len(n_per)
    rows = np.column_stack(
        (-frames.enu_from_azel(g["az_rad"], g["el_rad"]), np.ones(len(g["az_rad"])))
    )
    N = np.zeros((E, 4, 4))
    np.add.at(N, np.repeat(np.arange(E), n_per), rows[:, :, None] * rows[:, None, :])
    out = np.full(E, np.inf)
    ok = n_per >= 4
    if ok.any():
        ev, V = np.linalg.eigh(N[ok])
        good = ev[:, 0] > ev[:, -1] / COND_MAX
        H = np.einsum("eij,ej,ekj->eik", V, 1.0 / np.where(good[:, None], ev, 1.0), V)
        p = np.sqrt(np.trace(H[:, :3, :3], axis1=1, axis2=2))
        out[np.flatnonzero(ok)] = np.where(good, p, np.inf)
    return out


def usable(d: Dataset, max_pdop: float) -> bool:
    """The run's sky is usable: median PDOP over its epochs at most ``max_pdop``."""
    return bool(np.median(epoch_pdop(d)) <= max_pdop)


def expectation_runs(name: str, **overrides) -> Iterator[tuple[Scenario, Dataset]]:
    """The runs an ``[expect]`` table speaks of: scenario ``name`` (with ``overrides``) for
    seeds 0, 1, ... with a usable sky, ``expect.runs`` of them, ``expect.duration_s`` each.
    Raises ``RuntimeError`` if ``runs * MAX_SEEDS_PER_RUN`` seeds do not give them."""
    ex = load_scenario(name, 0, **overrides).expect
    found = 0
    for seed in range(ex.runs * MAX_SEEDS_PER_RUN):
        sc = load_scenario(name, seed, duration_s=ex.duration_s, **overrides)
        d = generate(sc, seed, ex.duration_s)
        if usable(d, ex.max_pdop):
            yield sc, d
            found += 1
            if found == ex.runs:
                return
    raise RuntimeError(f"{name}: fewer than {ex.runs} usable skies in the first seeds")


def sky_statistics(datasets: list[Dataset]) -> tuple[float, float]:
    """``(PDOP_rms, el_med_rad)`` of the UAV's sky over the runs (epochs with a finite
    PDOP; every observation's elevation)."""
    p = np.concatenate([epoch_pdop(d) for d in datasets])
    p = p[np.isfinite(p)]
    el = np.concatenate([d["gnss.uav.el_rad"] for d in datasets])
    return float(np.sqrt(np.mean(p * p))), float(np.median(el))
