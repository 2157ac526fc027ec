"""How often the differential filter fixes its integers, and how often wrongly: the figures
the experiments and the RINEX bench share.

Per epoch a run gives the solution's fix state (``single``, ``float``, ``fixed``) and its
baseline's error against the true relative vector (the simulator's truth, UAV minus UGV);
a run's figures are

* ``fix_rate``: the share of its epochs after the first :data:`FIX_AFTER_S` that are
  fixed (epochs without a solution count as not fixed);
* ``wrong_fix_share``: the share of its fixed epochs whose baseline is more than
  :data:`WRONG_FIX_M` off (a wrong integer moves it by a wavelength, 19 cm on L1);
* ``float_share``, ``single_share`` over the same epochs as ``fix_rate``.
"""

from __future__ import annotations

import numpy as np

from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.runrecord import finite_or_none

FIX_AFTER_S = 60.0
"""The fix rate counts the epochs after this long (the float filter's first minute out)."""
WRONG_FIX_M = 0.10
"""A fixed baseline farther than this from the true one is a wrong fix."""


def baseline_error_m(sol, truth_uav_ecef_m: np.ndarray, truth_ugv_ecef_m: np.ndarray) -> float:
    """``|baseline - true|`` (m) of a NavSolution's relative solution, in the ENU frame at
    the solution it is given in; NaN without one."""
    b = np.asarray(sol.baseline_enu_m, dtype=float)
    if not np.all(np.isfinite(b)):
        return float("nan")
    lat, lon, _ = ecef2lla(np.asarray(sol.pos_ecef_m, dtype=float))
    R = R_enu2ecef(float(lat), float(lon))
    true = R.T @ (np.asarray(truth_uav_ecef_m, float) - np.asarray(truth_ugv_ecef_m, float))
    return float(np.linalg.norm(b - true))


def fix_figures(
    t_rel_s: np.ndarray, states: np.ndarray, baseline_err_m: np.ndarray, epochs_after: int
) -> dict:
    """A run's figures (module docstring): per solution its time since the run's start
    ``t_rel_s``, fix state and baseline error; ``epochs_after`` the run's epochs after
    :data:`FIX_AFTER_S` (with a solution or not)."""
    t = np.asarray(t_rel_s, dtype=float)
    st = np.asarray(states, dtype=str)
    err = np.asarray(baseline_err_m, dtype=float)
    late = t > FIX_AFTER_S
    fixed = st == "fixed"
    n_fixed = int(np.count_nonzero(fixed))
    wrong = int(np.count_nonzero(fixed & ~(err <= WRONG_FIX_M)))

    def share(k: int) -> float | None:  # None for a run no longer than FIX_AFTER_S
        return finite_or_none(k / epochs_after) if epochs_after > 0 else None

    return {
        "fix_rate": share(int(np.count_nonzero(fixed & late))),
        "float_share": share(int(np.count_nonzero((st == "float") & late))),
        "single_share": share(epochs_after - int(np.count_nonzero(late & (st != "single")))),
        "fixed_epochs": n_fixed,
        "wrong_fixes": wrong,
        "wrong_fix_share": finite_or_none(wrong / n_fixed) if n_fixed else None,
    }


def pooled(per_run: list[dict]) -> dict:
    """The figures over runs: the mean of the runs' fix rates, and the wrong fixes over
    every fixed epoch of every run."""
    rates = [p["fix_rate"] for p in per_run if p.get("fix_rate") is not None]
    fixed = sum(p.get("fixed_epochs", 0) for p in per_run)
    wrong = sum(p.get("wrong_fixes", 0) for p in per_run)
    return {
        "fix_rate": float(np.mean(rates)) if rates else None,
        "fix_rate_median": float(np.median(rates)) if rates else None,
        "fixed_epochs": int(fixed),
        "wrong_fixes": int(wrong),
        "wrong_fix_share": wrong / fixed if fixed else None,
    }
