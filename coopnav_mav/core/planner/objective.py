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
* ``filter``: the trace after the range on the joint (UAV position, anchor error) state,
  with the anchor's reported accuracy, the linearisation penalty and the previous range's
  line of sight already in (:mod:`.information`), m^2.

Every objective evaluates all candidates in one batched call (the Sherman-Morrison form in
:mod:`coopnav_mav.core.dop`); lower is better; inf marks a singular geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core import dop
from coopnav_mav.core.planner import information
from coopnav_mav.core.planner.config import DEFAULT_SIGMA_UWB_M, PlannerConfig


@dataclass(frozen=True, slots=True, eq=False)
class Objective:
    """A prepared objective: ``evaluate(pos_uav_enu_m, cands_enu_m) -> (M,)``.

    ``G`` is the UAV's geometry matrix (ENU position columns); ``P_pos_enu_m2`` the filter
    covariance used by ``covariance`` (None: the GNSS-only covariance); ``Z0`` the joint
    prior of ``filter`` (:func:`.information.joint_prior`); ``note`` records a fallback
    taken while preparing."""

    kind: str
    G: np.ndarray
    uwb_sigma_ratio: float
    P_pos_enu_m2: np.ndarray | None
    sigma_uwb_m: float
    sigma_ure_m: float
    note: str = ""
    Z0: np.ndarray | None = None
    sigma_range_m: float = 0.0  # filter: the white part of a range (radio and anchor)

    def evaluate(self, pos_uav_enu_m: np.ndarray, cands_enu_m: np.ndarray) -> np.ndarray:
        cands = np.atleast_2d(np.asarray(cands_enu_m, dtype=float))
        if self.kind == "filter":
            d = np.asarray(pos_uav_enu_m, dtype=float) - cands
            rho = np.linalg.norm(d, axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                u = d / rho[:, None]
            return information.trace_after_range(self.Z0, u, rho, self.sigma_range_m)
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
    anchor_cov_enu_m2: np.ndarray | None = None,
    prev_los: tuple[np.ndarray, np.ndarray] | None = None,
) -> Objective:
    """Prepare ``cfg.objective`` for one epoch's geometry ``G``.

    ``filter`` only: ``anchor_cov_enu_m2`` the anchor's reported-position covariance (None:
    exact), ``prev_los`` the recent ranges' (unit lines of sight UGV -> UAV ``(K, 3)``,
    ranges ``(K,)`` m)."""
    G = _check_G(G)
    s_uwb = DEFAULT_SIGMA_UWB_M if sigma_uwb_m is None else float(sigma_uwb_m)
    if not (np.isfinite(s_uwb) and s_uwb > 0):
        raise ValueError(f"planner: sigma_uwb_m must be finite and > 0 (got {sigma_uwb_m!r})")
    if cfg.objective == "pdop":
        return Objective("pdop", G, 1.0, None, s_uwb, cfg.sigma_ure_m)
    ratio = cfg.weighted_ratio(s_uwb)
    if cfg.objective == "weighted-pdop":
        return Objective("weighted-pdop", G, ratio, None, s_uwb, cfg.sigma_ure_m)
    P, note = _filter_cov(P_pos_enu_m2)
    if cfg.objective == "covariance":
        return Objective("covariance", G, ratio, P, s_uwb, cfg.sigma_ure_m, note)
    if P is None:
        P = gnss_cov(G, cfg.sigma_ure_m)
    A = None if anchor_cov_enu_m2 is None else _sym33("anchor_cov_enu_m2", anchor_cov_enu_m2)
    u0, rho0 = (None, None) if prev_los is None else prev_los
    s_range = float(np.hypot(s_uwb, cfg.anchor_white_m))
    Z0 = information.joint_prior(P, A, u0, rho0, s_range)
    return Objective("filter", G, ratio, P, s_uwb, cfg.sigma_ure_m, note, Z0, s_range)


def _sym33(name: str, M) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    if M.shape != (3, 3):
        raise ValueError(f"planner: {name} must be (3, 3) (got shape {M.shape})")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"planner: {name} has non-finite entries")
    return 0.5 * (M + M.T)  # a filter's P drifts from symmetry by round-off


def _filter_cov(P_pos_enu_m2) -> tuple[np.ndarray | None, str]:
    if P_pos_enu_m2 is None:
        return None, "no filter covariance: GNSS-only covariance used"
    P = np.asarray(P_pos_enu_m2, dtype=float)
    if P.shape == (3, 3) and not np.all(np.isfinite(P)):
        return None, "non-finite filter covariance: GNSS-only covariance used"
    return _sym33("P_pos_enu_m2", P), ""


def gnss_cov(G: np.ndarray, sigma_ure_m: float) -> np.ndarray:
    """The satellites' position covariance, ``(G^T G / sigma_URE^2 + I / V)^-1`` position
    block with the weak prior ``V`` (:data:`.information.DEGENERATE_VAR_M2`) on each
    unknown: ``sigma_URE^2 (G^T G)^-1`` within a share ``sigma_URE^2 GDOP^2 / V`` when the
    geometry is sound (a few per cent); with three satellites it keeps their two directions and gives the
    third (a ridge along which the clock and the position trade) the prior's 100 m --
    where a range is worth most, not the isotropic guess that would hide it."""
    G = np.asarray(G, dtype=float)
    N = G.T @ G / sigma_ure_m**2 + np.eye(G.shape[1]) / information.DEGENERATE_VAR_M2
    C = np.linalg.inv(N)[:3, :3]
    return 0.5 * (C + C.T)


def gnss_ridge(G: np.ndarray, sigma_ure_m: float) -> tuple[np.ndarray, float]:
    """The satellites' weakest direction ``r`` (unit ENU: :func:`gnss_cov`'s largest axis)
    and the variance they alone hold the UAV to along it, ``1 / (r^T N_pos r)`` with
    ``N_pos`` the position information, the clocks eliminated (kilometres, or inf, with
    three satellites: nothing tells two places on that line apart but the range)."""
    G = np.asarray(G, dtype=float)
    N = G.T @ G / sigma_ure_m**2
    N_pos = N[:3, :3] - N[:3, 3:] @ np.linalg.pinv(N[3:, 3:]) @ N[3:, :3]
    r = np.linalg.eigh(gnss_cov(G, sigma_ure_m))[1][:, -1]
    info = float(r @ N_pos @ r)
    return r, (1.0 / info if info > 1e-12 else np.inf)
