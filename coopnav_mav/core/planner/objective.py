"""What the planner minimises, for a ranging source at each of M candidate UGV positions.

With ``h = (r_uav - r_ugv) / ||r_uav - r_ugv||`` (paper Eq. 13, ENU):

* ``pdop``: the UAV's PDOP with the UWB row ``[h, 0]`` added to ``G`` (paper Eq. 13-14,
  18): the range counts like one more satellite.
* ``weighted-pdop``: the same with the row ``[h / rho, 0]``, ``rho = sigma_uwb / sigma_URE``
  (a 5 cm range against an ~8 m pseudorange weighs ~160 times a satellite).
* ``covariance``: the trace of the UAV's position covariance after a range update,
  ``tr(P+) = tr(P) - ||P h||^2 / (h^T P h + sigma_uwb^2)`` (m^2), with ``P`` the filter's
  predicted ENU position covariance.  Without one, ``P = sigma_URE^2 (G^T G)^-1_pos``: the
  marginal of that rank-1 update is then exactly ``sigma_URE^2 * weighted_pdop^2``, which
  is how it is computed (so a singular ``G`` that the range repairs is still handled).

Every objective evaluates all candidates in one batched call (the Sherman-Morrison form in
:mod:`coopnav_mav.core.dop`); lower is better; inf marks a singular geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core import dop
from coopnav_mav.core.planner.config import DEFAULT_SIGMA_UWB_M, PlannerConfig


@dataclass(frozen=True, slots=True, eq=False)
class Objective:
    """A prepared objective: ``evaluate(pos_uav_enu_m, cands_enu_m) -> (M,)``.

    ``G`` is the UAV's geometry matrix (ENU position columns); ``P_pos_enu_m2`` the filter
    covariance used by ``covariance`` (None: the GNSS-only covariance); ``note`` records a
    fallback taken while preparing."""

    kind: str
    G: np.ndarray
    uwb_sigma_ratio: float
    P_pos_enu_m2: np.ndarray | None
    sigma_uwb_m: float
    sigma_ure_m: float
    note: str = ""

    def evaluate(self, pos_uav_enu_m: np.ndarray, cands_enu_m: np.ndarray) -> np.ndarray:
        cands = np.atleast_2d(np.asarray(cands_enu_m, dtype=float))
        if self.kind == "covariance" and self.P_pos_enu_m2 is not None:
            return covariance_trace_after_range(
                self.P_pos_enu_m2,
                dop.uwb_unit_vectors(pos_uav_enu_m, cands),
                self.sigma_uwb_m,
            )
        vals = dop.augmented_pdop_grid(self.G, pos_uav_enu_m, cands, self.uwb_sigma_ratio)
        if self.kind == "covariance":
            return (self.sigma_ure_m * vals) ** 2
        return vals

    def with_geometry(self, G: np.ndarray) -> Objective:
        """The same objective for another epoch's geometry (the planning horizon)."""
        return Objective(
            self.kind,
            _check_G(G),
            self.uwb_sigma_ratio,
            self.P_pos_enu_m2,
            self.sigma_uwb_m,
            self.sigma_ure_m,
            self.note,
        )


def covariance_trace_after_range(
    P_pos_enu_m2: np.ndarray, u_uwb_enu: np.ndarray, sigma_uwb_m: float
) -> np.ndarray:
    """``tr(P - P h h^T P / (h^T P h + sigma^2))`` for each unit vector ``h`` ``(M, 3)``.

    This is the Kalman update of a range whose Jacobian with respect to the UAV position is
    ``h^T``; non-finite ``h`` (a candidate on top of the UAV) gives inf."""
    P = np.asarray(P_pos_enu_m2, dtype=float)
    h = np.atleast_2d(np.asarray(u_uwb_enu, dtype=float))
    Ph = h @ P  # (M, 3) rows are (P h)^T, P symmetric
    hPh = np.einsum("ij,ij->i", h, Ph)
    out = np.trace(P) - np.einsum("ij,ij->i", Ph, Ph) / (hPh + float(sigma_uwb_m) ** 2)
    out[~np.all(np.isfinite(h), axis=1)] = np.inf
    return out


def _check_G(G: np.ndarray) -> np.ndarray:
    G = np.asarray(G, dtype=float)
    if G.ndim != 2 or G.shape[1] < 4:
        raise ValueError(f"planner: G must be (N, 3 + n_clocks) (got shape {G.shape})")
    if not np.all(np.isfinite(G)):
        raise ValueError("planner: G has non-finite entries")
    return G


def make_objective(
    cfg: PlannerConfig,
    G: np.ndarray,
    P_pos_enu_m2: np.ndarray | None = None,
    sigma_uwb_m: float | None = None,
) -> Objective:
    """Prepare ``cfg.objective`` for one epoch's geometry ``G``."""
    G = _check_G(G)
    s_uwb = DEFAULT_SIGMA_UWB_M if sigma_uwb_m is None else float(sigma_uwb_m)
    if not (np.isfinite(s_uwb) and s_uwb > 0):
        raise ValueError(f"planner: sigma_uwb_m must be finite and > 0 (got {sigma_uwb_m!r})")
    if cfg.objective == "pdop":
        return Objective("pdop", G, 1.0, None, s_uwb, cfg.sigma_ure_m)
    ratio = cfg.weighted_ratio(s_uwb)
    if cfg.objective == "weighted-pdop":
        return Objective("weighted-pdop", G, ratio, None, s_uwb, cfg.sigma_ure_m)
    P, note = None, ""
    if P_pos_enu_m2 is None:
        note = "no filter covariance: GNSS-only covariance used"
    else:
        P = np.asarray(P_pos_enu_m2, dtype=float)
        if P.shape != (3, 3):
            raise ValueError(f"planner: P_pos_enu_m2 must be (3, 3) (got shape {P.shape})")
        if not np.all(np.isfinite(P)):
            P, note = None, "non-finite filter covariance: GNSS-only covariance used"
        else:
            P = 0.5 * (P + P.T)  # a filter's P drifts from symmetry by round-off
    return Objective("covariance", G, ratio, P, s_uwb, cfg.sigma_ure_m, note)
