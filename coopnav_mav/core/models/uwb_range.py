"""UWB range from the UAV's radio to the UGV's radio, a moving anchor (paper Eq. 9-10).

Observable (metres)::

    y = | r_uav - (a - M x_a) | + beta + c + eps

* ``r_uav`` the UAV position (ECEF), ``a`` the anchor position the UGV reported (its own
  navigation solution) and ``M x_a`` that report's error as a linear map of error-state
  entries ``x_a`` (the anchor's states; true anchor = ``a - M x_a``).  The paper takes the
  report as exact.  Here the anchor's uncertainty (its ``hacc``/``vacc``) is either added to
  the range variance along the line of sight (``u^T R Sigma_e R^T u``, mode ``white``) or
  carried as states (mode ``gm``): the UGV's fix errors are its multipath and
  broadcast-orbit errors, correlated over minutes to hours, so as white noise they would
  be averaged away by repeated ranges.

Correlated anchor (the navigator's ``gm`` mode when it knows the UGV's fix geometry): the
UGV's standalone fix is unweighted least squares, so its error is ``K eps`` with
``K = [(G^T G)^-1 G^T]_pos`` of its satellites (:func:`anchor_sensitivity`) and ``eps`` their
range errors -- the same broadcast-orbit errors the UAV's filter carries as states for the
satellites both see.  The range then reads ``|r_uav - a| + u^T K eps + beta + ...``: the
row has ``u^T K_j`` on satellite ``j``'s orbit state, so the filter knows that a UGV fix
and the UAV's own solution share their orbit errors (in open sky the range then carries
little absolute information, and the filter must not pretend otherwise).
* ``beta`` the radio's bias: ``los_bias_m`` or ``nlos_bias_m`` of
  :class:`~coopnav_mav.core.sensor_specs.UwbSpec`, weighted by the probability that the
  direct path was blocked (:func:`nlos_probability`, from the radio's first-path and total
  powers), the mixture's spread added to the variance (:func:`bias`).
* ``eps`` white, ``max(filter_sigma_m, range_sigma_m)`` (the paper's 5 cm, or the radio's
  own figure if worse).

Linearisation (the navigator's :mod:`coopnav_mav.core.nav.uwb`): the row's line of sight
``u`` is the estimate's at every range, and what a linear row neglects, the curvature
``c_u(d) = |d| - u . d >= 0`` (about ``|e_perp|^2 / 2 rho``), is a state per anchor
(``(("anchor", id), "curv")``) carried exactly from one ``u`` to the next, its prior from
:func:`curvature`.  With 10 m of cross-range uncertainty at 100 m it is 0.5 m, ten times
the radio's noise.

Partials: ``d y / d r_uav = u^T`` with ``u = (r_uav - a) / |r_uav - a|`` (Eq. 9: position
columns only, no clock, troposphere or ambiguity), ``d y / d x_anchor = u^T M``,
``d y / d c = 1``, and ``d y / d b = 1`` on the pair of radios' own offset when the spec
carries it as a state (``bias_state_sigma_m > 0``: ``beta`` is then the flag's bias plus
``b``).  ``hacc`` is read as the horizontal radial 1-sigma
(``sigma_E^2 + sigma_N^2 = hacc^2``, as a GNSS receiver reports ``h_acc`` from
``HDOP * sigma``), so each horizontal axis has ``hacc^2 / 2``.
"""

from __future__ import annotations

import math

import numpy as np

from coopnav_mav.core.models import pseudorange
from coopnav_mav.core.process import POS
from coopnav_mav.core.sensor_specs import UwbSpec

MIN_RANGE_M = 0.05
"""Below this the line of sight is undefined; such ranges are refused by the navigator."""


def predict(
    uav_pos_ecef_m: np.ndarray,
    anchor_pos_ecef_m: np.ndarray,
    anchor_err_enu_m: np.ndarray | None = None,
    R_enu2ecef: np.ndarray | None = None,
    bias_m: float = 0.0,
) -> tuple[float, np.ndarray]:
    """``(range_m, u_ecef)``: predicted range and unit vector anchor -> UAV."""
    a = np.asarray(anchor_pos_ecef_m, dtype=float)
    if anchor_err_enu_m is not None and R_enu2ecef is not None:
        a = a + R_enu2ecef @ np.asarray(anchor_err_enu_m, dtype=float)
    d = np.asarray(uav_pos_ecef_m, dtype=float) - a
    rng = float(np.sqrt(d @ d))
    return rng + bias_m, d / max(rng, 1e-12)


def curvature(u_ecef: np.ndarray, range_m: float, P_rel_m2: np.ndarray) -> tuple[float, float]:
    """``(bias_m, var_m2)`` of the second-order range terms for a relative-position
    covariance ``P_rel_m2`` (3, 3, ECEF) (module docstring)."""
    u = np.asarray(u_ecef, dtype=float)
    M = (np.eye(3) - np.outer(u, u)) / max(float(range_m), MIN_RANGE_M)
    MP = M @ np.asarray(P_rel_m2, dtype=float)
    return 0.5 * float(np.trace(MP)), 0.5 * float(np.sum(MP * MP.T))


def split_variance(u_ecef: np.ndarray, P_rel_m2: np.ndarray) -> tuple[float, float]:
    """``(along, perp)``: the relative position's variance (m^2) along the line of sight,
    and its largest variance across it."""
    u = np.asarray(u_ecef, dtype=float)
    P = np.asarray(P_rel_m2, dtype=float)
    Q = np.eye(3) - np.outer(u, u)
    return float(u @ P @ u), float(np.max(np.linalg.eigvalsh(Q @ P @ Q)))


def jacobian(u_ecef: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(d y / d r_uav (3,), d y / d x_anchor (k,))`` for the anchor-error map ``M``
    (3, k) (module docstring)."""
    u = np.asarray(u_ecef, dtype=float)
    return u.copy(), u @ np.asarray(M, dtype=float)


def relative_ecef(
    uav_pos_ecef_m: np.ndarray, anchor_pos_ecef_m: np.ndarray, M: np.ndarray, x_anchor: np.ndarray
) -> np.ndarray:
    """``r_uav - (a - M x_a)``: the UAV's position relative to the anchor's best estimate."""
    return (
        np.asarray(uav_pos_ecef_m, float)
        - np.asarray(anchor_pos_ecef_m, float)
        + np.asarray(M, float) @ np.asarray(x_anchor, float)
    )


def rows(
    u_ref_ecef: np.ndarray,
    n: int,
    anchor_cols: np.ndarray,
    M: np.ndarray,
    curv_col: int | None,
    bias_col: int | None = None,
) -> np.ndarray:
    """The range's row ``h`` (n,) on the error state, linearised along ``u_ref_ecef``: the
    UAV's position, the anchor's states ``anchor_cols`` through ``M``, the curvature state
    ``curv_col`` and the radios' offset state ``bias_col`` (None: none)."""
    h = np.zeros(n)
    h[POS], h_a = jacobian(u_ref_ecef, M)
    h[anchor_cols] += h_a
    if curv_col is not None:
        h[curv_col] = 1.0
    if bias_col is not None:
        h[bias_col] = 1.0
    return h


def predict_state(
    uav_pos_ecef_m: np.ndarray,
    anchor_pos_ecef_m: np.ndarray,
    x: np.ndarray,
    anchor_cols: np.ndarray,
    M: np.ndarray,
    curv_col: int | None,
    bias_col: int | None = None,
    bias_m: float = 0.0,
) -> float:
    """The range predicted from a whole nominal state (the UAV position and the error
    state's nominal vector ``x``): ``|d| + beta + c`` with ``beta`` the flag's ``bias_m``
    plus the radios' offset state.  What the filter fuses and :func:`rows` differentiates
    at the reference."""
    d = relative_ecef(uav_pos_ecef_m, anchor_pos_ecef_m, M, x[anchor_cols])
    if bias_col is not None:
        bias_m += float(x[bias_col])
    c = 0.0 if curv_col is None else float(x[curv_col])
    return float(np.sqrt(d @ d)) + bias_m + c


def anchor_var_enu(hacc_m: float, vacc_m: float) -> np.ndarray:
    """Per-axis variance (E, N, U) of the anchor's reported position (m^2)."""
    h2 = max(float(hacc_m), 0.0) ** 2 / 2.0
    return np.array([h2, h2, max(float(vacc_m), 0.0) ** 2])


def nlos_probability(spec: UwbSpec, rx_power_dbm: float, fp_power_dbm: float) -> float:
    """The probability that the direct path was blocked, from the radio's total and
    first-path powers: ``D = RX - FP`` is about ``N(fp_deficit_los_db, .)`` in line of sight
    and ``N(fp_deficit_nlos_db, .)`` through an obstacle (each spread by the two reports'
    noise), Bayes with the prior ``nlos_prior``; the prior itself without both powers."""
    p0 = spec.nlos_prior
    d = float(rx_power_dbm) - float(fp_power_dbm)
    if not math.isfinite(d):
        return p0
    n2 = 2.0 * spec.power_noise_db**2
    s_l = math.sqrt(spec.fp_deficit_los_sigma_db**2 + n2)
    s_n = math.sqrt(spec.fp_deficit_nlos_sigma_db**2 + n2)
    # log-likelihood ratio NLOS : LOS of D, then the posterior's odds
    llr = (-0.5 * ((d - spec.fp_deficit_nlos_db) / s_n) ** 2 - math.log(s_n)
           + 0.5 * ((d - spec.fp_deficit_los_db) / s_l) ** 2 + math.log(s_l))  # fmt: skip
    lo = max(min(llr + math.log(p0 / (1.0 - p0)), 700.0), -700.0) if 0.0 < p0 < 1.0 else None
    if lo is None:
        return p0
    return 1.0 / (1.0 + math.exp(-lo))


def nlos_posterior(spec: UwbSpec, p_nlos: float, innovation_m: float, var_m2: float) -> float:
    """``p_nlos`` updated by the range's own innovation (before the radio's bias) of prior
    variance ``var_m2``: the two biases' Gaussian likelihoods of it, Bayes."""
    if not (math.isfinite(innovation_m) and var_m2 > 0.0) or not 0.0 < p_nlos < 1.0:
        return p_nlos
    q = (innovation_m - spec.los_bias_m) ** 2 - (innovation_m - spec.nlos_bias_m) ** 2
    lo = 0.5 * q / var_m2 + math.log(p_nlos / (1.0 - p_nlos))
    return 1.0 / (1.0 + math.exp(-max(min(lo, 700.0), -700.0)))


def bias(spec: UwbSpec, p_nlos: float) -> tuple[float, float]:
    """``(bias_m, extra_var_m2)`` of the radio when its direct path is blocked with
    probability ``p_nlos``: the mixture's mean and its spread ``p (1 - p) (b_N - b_L)^2``."""
    p = min(max(float(p_nlos), 0.0), 1.0)
    db = spec.nlos_bias_m - spec.los_bias_m
    return spec.los_bias_m + p * db, p * (1.0 - p) * db * db


def noise(
    spec: UwbSpec,
    range_sigma_m: float,
    u_ecef: np.ndarray | None = None,
    R_enu2ecef: np.ndarray | None = None,
    anchor_var_enu_m2: np.ndarray | None = None,
) -> float:
    """White range variance (m^2): radio noise and (mode ``white``, when
    ``anchor_var_enu_m2`` is given) the anchor uncertainty along the line of sight."""
    sig = max(spec.filter_sigma_m, float(range_sigma_m) if np.isfinite(range_sigma_m) else 0.0)
    var = sig * sig
    if anchor_var_enu_m2 is not None and u_ecef is not None and R_enu2ecef is not None:
        u_enu = np.asarray(u_ecef, dtype=float) @ R_enu2ecef
        var += float(u_enu * u_enu @ np.asarray(anchor_var_enu_m2, dtype=float))
    return var


def anchor_sensitivity(
    sat_pos_tx_ecef_m: np.ndarray, anchor_pos_ecef_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(K (3, n), m (n,), el_rad (n,))``: how the anchor's standalone fix moves per metre
    of range error on each of its ``n`` satellites (ECEF; ``G = [-u^T, 1]``, unit weights as
    :func:`coopnav_mav.core.spp.solve_spp`), their troposphere mapping values and
    elevations.

    Raises ``ValueError`` for a degenerate geometry (fewer than 4 satellites)."""
    geom = pseudorange.geometry(sat_pos_tx_ecef_m, anchor_pos_ecef_m)
    n = geom.range_m.size
    if n < 4:
        raise ValueError(f"anchor fix geometry needs 4 or more satellites, got {n}")
    G = np.column_stack((-geom.u_ecef, np.ones(n)))
    K = np.linalg.solve(G.T @ G, G.T)[:3]
    return K, geom.tropo_map, geom.el_rad
