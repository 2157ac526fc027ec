"""The ``filter`` objective: what a range from each candidate would do to the filter.

A candidate UGV position ``c`` is scored by the trace of the UAV's position covariance
after a range from it (m^2, lower is better), with three things the PDOP objectives leave
out:

1. *The filter's own covariance and the anchor's real error.*  The state is the UAV's
   position error ``dr`` (ENU, prior ``P``: the navigator's position block) and the
   anchor's reported-position error ``b`` (prior ``A``, the UGV's reported accuracy: the
   companion passes ``diag(hacc^2/2, hacc^2/2, vacc^2)``, hacc a horizontal radial sigma as
   the navigator reads it), jointly ``Z = [[P, 0], [0, A]]``.  A range from ``c`` sees the
   relative position: row ``h = [u^T, -u^T]``, ``u = (r_uav - c) / rho``, noise
   ``sigma_uwb^2 + anchor_white_m^2 + sigma_curv^2``.  ``b`` is one error common to every
   range of the horizon (the UGV's GNSS error is correlated over minutes), so ranges along
   one line of sight stop informing ``dr`` once they have pinned ``u . (dr - b)``.

2. *Changes of the line of sight.*  The recent ranges' directions ``u_1 .. u_K`` (from
   where the UGV ranged, over the anchor error's correlation time) are already in the
   filter; the prior is ``Z`` conditioned on each in turn,
   ``Z <- Z - Z h_k h_k^T Z / (h_k^T Z h_k + R_k)``.  A candidate on a line of sight
   already used (a parked UGV, or one driving back where it came from) then adds almost
   nothing (only the white noise against the metres of ``b``), one from a new direction
   adds what that direction's ``dr`` lacks.  ``P`` holds those ranges already, so this
   counts them twice; the double count is bounded by ``b`` (a range cannot pin ``dr``
   below the anchor's own error) and falls on every candidate alike: it is a ranking
   device, not a forecast of the filter's covariance.

3. *Linearisability.*  The range is ``|d|``, ``d = dr - b`` plus the nominal; across the
   line of sight it curves by ``c = |d_perp|^2 / (2 rho)``.  Under ``d ~ N(0, Q)``
   (``Q`` the relative-position covariance of ``Z_0``), ``var c = tr((Pi Q Pi)^2) / (2 rho^2)``
   with ``Pi = I - u u^T`` (Gelb's second-order term; the filter carries ``c`` as a state,
   so its mean costs nothing, its spread does), and
   ``tr((Pi Q Pi)^2) = tr(Q^2) - 2 u^T Q^2 u + (u^T Q u)^2``.  Added to the range noise,
   it penalises short ranges when the UAV's cross-range sigma is large against them.

The score of ``M`` candidates is a handful of ``(M, 6)`` array operations (one rank-1
update each, from the common ``Z_0``), no loop over candidates.
"""

from __future__ import annotations

import numpy as np

DEGENERATE_VAR_M2 = 1.0e4
"""Per-axis position variance assumed when neither the filter nor the satellites give one
(fewer than four satellites and no filter covariance): (100 m)^2."""


def _rows(u: np.ndarray) -> np.ndarray:
    """``(M, 6)`` rows ``[u, -u]`` of a range on ``(dr, b)``."""
    return np.concatenate((u, -u), axis=1)


def relative_cov(Z: np.ndarray) -> np.ndarray:
    """Covariance of ``dr - b`` from the joint ``Z`` (6, 6)."""
    return Z[:3, :3] - Z[:3, 3:] - Z[3:, :3] + Z[3:, 3:]


def curvature_var(Q: np.ndarray, u: np.ndarray, rho_m: np.ndarray) -> np.ndarray:
    """``var c = tr((Pi Q Pi)^2) / (2 rho^2)`` for each unit ``u`` (M, 3) and range ``rho``
    (M,), m^2 (module docstring, 3)."""
    Qu = u @ Q  # (M, 3): rows (Q u)^T, Q symmetric
    uQu = np.einsum("ij,ij->i", u, Qu)
    uQ2u = np.einsum("ij,ij->i", Qu, Qu)
    t = float(np.sum(Q * Q)) - 2.0 * uQ2u + uQu * uQu
    return np.maximum(t, 0.0) / (2.0 * rho_m * rho_m)


def joint_prior(
    P_pos_enu_m2: np.ndarray,
    anchor_cov_enu_m2: np.ndarray | None,
    u_prev_enu: np.ndarray | None = None,
    rho_prev_m=None,
    sigma_range_m: float = 0.05,
) -> np.ndarray:
    """``Z_0``: the joint (UAV position, anchor error) covariance, conditioned on the
    recent ranges' lines of sight ``u_prev_enu`` ``(K, 3)`` (or one ``(3,)``) at ranges
    ``rho_prev_m`` ``(K,)`` when there were any (docstring, 1-2)."""
    Z = np.zeros((6, 6))
    Z[:3, :3] = P_pos_enu_m2
    if anchor_cov_enu_m2 is not None:
        Z[3:, 3:] = anchor_cov_enu_m2
    if u_prev_enu is None or rho_prev_m is None:
        return Z
    U = np.asarray(u_prev_enu, dtype=float).reshape(-1, 3)
    rho = np.asarray(rho_prev_m, dtype=float).reshape(-1)
    for u, r in zip(U, rho, strict=True):  # K <= a few tens, 6x6: not the hot path
        R = sigma_range_m**2 + curvature_var(relative_cov(Z), u[None, :], np.array([r]))[0]
        h = _rows(u[None, :])[0]
        Zh = Z @ h
        Z = Z - np.outer(Zh, Zh) / (float(h @ Zh) + R)
    return Z


def trace_after_range(
    Z0: np.ndarray, u_enu: np.ndarray, rho_m: np.ndarray, sigma_range_m: float
) -> np.ndarray:
    """``tr`` of the UAV's position block after one range from each candidate (M,), m^2;
    inf where the line of sight is undefined (a candidate on the UAV).  ``sigma_range_m``:
    the white part of the range, ``sqrt(sigma_uwb^2 + sigma_w^2)``."""
    u = np.atleast_2d(np.asarray(u_enu, dtype=float))
    rho = np.asarray(rho_m, dtype=float).reshape(-1)
    bad = ~(np.all(np.isfinite(u), axis=1) & (rho > 0))
    u = np.where(bad[:, None], 0.0, u)
    rho = np.where(bad, 1.0, rho)
    R = sigma_range_m**2 + curvature_var(relative_cov(Z0), u, rho)
    h = _rows(u)
    Zh = h @ Z0  # rows (Z0 h)^T
    hZh = np.einsum("ij,ij->i", h, Zh)
    out = np.trace(Z0[:3, :3]) - np.einsum("ij,ij->i", Zh[:, :3], Zh[:, :3]) / (hZh + R)
    out[bad] = np.inf
    return out
