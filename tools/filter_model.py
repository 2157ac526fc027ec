"""The filter's own noise models for a simulated run: ``--filter-model matched|nominal|mismatched``.

A real filter is not handed the statistics of the errors it meets.  Its GNSS and UWB noise
models are its configuration (:class:`~coopnav_mav.core.nav.config.NavConfig`), and an
experiment says which it flies with:

* ``matched``: the scenario's own specifications (the filter told the truth);
* ``nominal``: the filter's defaults whatever the scenario (``NavConfig()``'s GNSS, anchor
  receiver and UWB specifications);
* ``mismatched`` (the experiments' default): the scenario's specifications each off by a
  factor drawn log-uniformly in ``[1/2, 2]`` -- the zero-elevation multipath sigma (code and
  phase together) and its time constant, separately for the UAV's and the UGV's receiver;
  the broadcast orbit and satellite-clock error (one factor: both receivers see the same
  orbits); the UWB radio's noise.  The factors come from the run's seed through their own
  ``SeedSequence`` child, so a seed gives the same filter every time and the simulator's
  numbers do not change.

The IMU and clock specifications stay the scenario's (datasheet values a user has).
"""

from __future__ import annotations

import dataclasses

import numpy as np

FILTER_MODELS = ("matched", "nominal", "mismatched")
DEFAULT_FILTER_MODEL = "mismatched"
MISMATCH_MAX = 2.0
"""Each factor lies in ``[1 / MISMATCH_MAX, MISMATCH_MAX]`` (log-uniform)."""
FACTOR_NAMES = (
    "uav_mp_sigma", "uav_mp_tau", "ugv_mp_sigma", "ugv_mp_tau", "orbit", "uwb_noise",
)  # fmt: skip
SEED_STREAM = 1001
"""The ``SeedSequence`` spawn key of the factors: apart from every simulator stream
(:data:`sitl_sim.errors.STREAM_IDS`)."""


def factors(seed: int) -> dict[str, float]:
    """The mismatch factors of run ``seed`` (module docstring)."""
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(SEED_STREAM,)))
    exps = rng.uniform(-1.0, 1.0, len(FACTOR_NAMES))
    return {k: float(MISMATCH_MAX**e) for k, e in zip(FACTOR_NAMES, exps, strict=True)}


def _gnss(spec, mp_sigma: float, mp_tau: float, orbit: float):
    return dataclasses.replace(
        spec,
        mp_sigma_m=spec.mp_sigma_m * mp_sigma,
        mp_phase_sigma_m=spec.mp_phase_sigma_m * mp_sigma,
        mp_tau_s=spec.mp_tau_s * mp_tau,
        orbit_error_rac_m=tuple(v * orbit for v in spec.orbit_error_rac_m),
        sat_clock_error_m=spec.sat_clock_error_m * orbit,
    )


def sensor_models(sc, model: str, seed: int) -> tuple[dict, dict[str, float] | None]:
    """``(fields, factors)``: the :class:`NavConfig` fields of the filter's sensor models for
    scenario ``sc`` (``imu``, ``clock`` and, but for ``nominal``, ``gnss``, ``ugv_gnss``,
    ``uwb``) and the mismatch factors (None unless ``mismatched``)."""
    if model not in FILTER_MODELS:
        raise ValueError(f"filter model {model!r} is not one of {', '.join(FILTER_MODELS)}")
    fields: dict = {"imu": sc.imu, "clock": sc.clock}
    if model == "nominal":
        return fields, None
    fields |= {"gnss": sc.uav_gnss, "ugv_gnss": sc.ugv_gnss, "uwb": sc.uwb}
    if model == "matched":
        return fields, None
    f = factors(seed)
    u = sc.uwb
    fields["gnss"] = _gnss(sc.uav_gnss, f["uav_mp_sigma"], f["uav_mp_tau"], f["orbit"])
    fields["ugv_gnss"] = _gnss(sc.ugv_gnss, f["ugv_mp_sigma"], f["ugv_mp_tau"], f["orbit"])
    fields["uwb"] = dataclasses.replace(
        u,
        filter_sigma_m=u.filter_sigma_m * f["uwb_noise"],
        los_sigma_m=u.los_sigma_m * f["uwb_noise"],
        nlos_sigma_m=u.nlos_sigma_m * f["uwb_noise"],
    )
    return fields, f


def nav_config(sc, model: str = "matched", seed: int = 0, **overrides):
    """The filter's :class:`~coopnav_mav.core.nav.config.NavConfig` for scenario ``sc``
    flown with ``model`` on run ``seed``; ``overrides`` replace or add fields."""
    from coopnav_mav.core.nav.config import NavConfig

    fields, _ = sensor_models(sc, model, seed)
    return NavConfig(**(fields | overrides))


def add_arg(p) -> None:
    """``--filter-model`` on an experiment's parser (default ``mismatched``)."""
    p.add_argument("--filter-model", choices=FILTER_MODELS, default=DEFAULT_FILTER_MODEL,
                   help="the filter's GNSS and UWB noise models: the scenario's (matched), "
                        "its own defaults (nominal), or the scenario's each off by a seeded "
                        "factor in [1/2, 2] (mismatched, the default)")  # fmt: skip
