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
    (M,), m^2 (module docstring, 3); ``Q`` one (3, 3) or one per row (M, 3, 3)."""
    if Q.ndim == 2:
        Qu = u @ Q  # (M, 3): rows (Q u)^T, Q symmetric
        trQ2 = float(np.sum(Q * Q))
    else:
        Qu = np.einsum("mij,mj->mi", Q, u)
        trQ2 = np.einsum("mij,mij->m", Q, Q)
    uQu = np.einsum("ij,ij->i", u, Qu)
    uQ2u = np.einsum("ij,ij->i", Qu, Qu)
    t = trQ2 - 2.0 * uQ2u + uQu * uQu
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
    return joint_prior_many(P_pos_enu_m2, [(anchor_cov_enu_m2, u_prev_enu, rho_prev_m)],
                            sigma_range_m)  # fmt: skip


def joint_prior_many(P_pos_enu_m2: np.ndarray, anchors, sigma_range_m: float = 0.05) -> np.ndarray:
    """:func:`joint_prior` for several anchors: ``anchors`` a list of ``(anchor_cov or None,
    u_prev (K, 3) or None, rho_prev (K,) or None)``, one per UGV; the state
    ``[dr, b_1 .. b_U]`` (``3 + 3 U``), each anchor's past lines of sight on its own ``b``."""
    U = len(anchors)
    Z = np.zeros((3 + 3 * U, 3 + 3 * U))
    Z[:3, :3] = P_pos_enu_m2
    for i, (A, _, _) in enumerate(anchors):
        if A is not None:
            Z[3 + 3 * i : 6 + 3 * i, 3 + 3 * i : 6 + 3 * i] = A
    for i, (_, u_prev, rho_prev) in enumerate(anchors):
        if u_prev is None or rho_prev is None:
            continue
        b = slice(3 + 3 * i, 6 + 3 * i)
        Us = np.asarray(u_prev, dtype=float).reshape(-1, 3)
        rho = np.asarray(rho_prev, dtype=float).reshape(-1)
        for u, r in zip(Us, rho, strict=True):  # K <= a few tens, small: not the hot path
            Q = Z[:3, :3] - Z[:3, b] - Z[b, :3] + Z[b, b]
            R = sigma_range_m**2 + curvature_var(Q, u[None, :], np.array([r]))[0]
            h = np.zeros(len(Z))
            h[:3], h[b] = u, -u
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


def horizon_trace(
    Z0: np.ndarray,
    uav_enu_m: np.ndarray,
    ugv_enu_m: np.ndarray,
    dt_s: np.ndarray,
    P_ss_enu_m2: np.ndarray,
    tau_uav_s: float,
    anchor_cov_enu_m2: np.ndarray,
    tau_anchor_s: float,
    sigma_range_m: float,
    ranges_per_s: float = 1.0,
    max_range_m: float = np.inf,
) -> np.ndarray:
    """The UAV's mean position variance over a planning horizon (m^2, lower is better) for
    each of ``M`` plans of ``U`` UGVs (a receding-horizon Kalman recursion, vectorised over
    the plans: one array step per horizon sample).

    State ``[dr, b_1 .. b_U]`` (the UAV's position error, each anchor's reported-position
    error; ``Z0`` its prior, :func:`joint_prior`'s for one UGV).  At each sample ``j``, after
    ``dt_s[j]`` seconds:

    * propagation: each error is first-order Gauss-Markov toward its own level, ``dr`` with
      ``tau_uav_s`` toward ``P_ss`` (what the satellites alone hold the UAV to: its
      multipath's correlation time and the GNSS-only covariance), each ``b_i`` with
      ``tau_anchor_s`` toward ``anchor_cov``: ``Z <- F Z F + (1 - phi^2) S``;
    * update: the ``dt * ranges_per_s`` ranges of the interval from each UGV at its planned
      position ``ugv_enu_m[:, j, i]`` to the UAV's predicted ``uav_enu_m[j]``, one row
      ``[u, .., -u, ..]`` with the noise ``(sigma_range^2 + var c) / n`` (none beyond
      ``max_range_m``), ``var c`` the curvature's from the plan's own covariance of
      ``dr - b_i`` then (it shrinks as the plan's ranges come in);

    and the score is ``sum_j dt_j tr(Z_j[dr]) / sum_j dt_j``.  ``ugv_enu_m``: ``(M, J, 3)``
    for one UGV or ``(M, J, U, 3)``."""
    U3 = np.asarray(ugv_enu_m, dtype=float)
    if U3.ndim == 3:
        U3 = U3[:, :, None, :]
    M, J, U, _ = U3.shape
    n = 3 + 3 * U
    Z0 = np.asarray(Z0, dtype=float)
    if Z0.shape != (n, n):
        raise ValueError(f"planner: Z0 must be ({n}, {n}) for {U} UGV(s) (got {Z0.shape})")
    dt = np.asarray(dt_s, dtype=float)
    uav = np.asarray(uav_enu_m, dtype=float)
    A = np.asarray(anchor_cov_enu_m2, dtype=float)
    A = np.broadcast_to(A, (U, 3, 3)) if A.ndim == 2 else A
    S = np.zeros((n, n))
    S[:3, :3] = P_ss_enu_m2
    for i in range(U):
        S[3 + 3 * i : 6 + 3 * i, 3 + 3 * i : 6 + 3 * i] = A[i]
    # every sample's lines of sight at once, (J, U, M, 3); the loop below then works in
    # place on preallocated arrays (the same operations in the same order: the same bits)
    D = np.ascontiguousarray((uav[None, :, None, :] - U3).transpose(1, 2, 0, 3))
    RHO = np.linalg.norm(D, axis=-1)
    OK = (RHO > 1.0) & (RHO <= max_range_m)
    RHO1 = np.where(OK, RHO, 1.0)
    UU = D / RHO1[..., None]
    Z = np.broadcast_to(Z0, (M, n, n)).copy()
    acc = np.zeros(M)
    h = np.zeros((M, n))
    T = np.empty((M, n, n))
    Q = np.empty((M, 3, 3))
    s2 = sigma_range_m**2
    for j in range(J):  # the horizon's samples (about ten), each vectorised over the plans
        phi = np.empty(n)
        phi[:3] = np.exp(-dt[j] / tau_uav_s)
        phi[3:] = np.exp(-dt[j] / tau_anchor_s)
        F2 = np.outer(phi, phi)
        Z *= F2
        Z += (1.0 - F2) * S
        n_rng = dt[j] * ranges_per_s
        if n_rng > 0:
            for i in range(U):
                ok, u = OK[j, i], UU[j, i]
                b = slice(3 + 3 * i, 6 + 3 * i)
                np.subtract(Z[:, :3, :3], Z[:, :3, b], out=Q)  # of dr - b_i
                Q -= Z[:, b, :3]
                Q += Z[:, b, b]
                R = (s2 + curvature_var(Q, u, RHO1[j, i])) / n_rng
                h[:] = 0.0
                h[:, :3] = u
                np.negative(u, out=h[:, b])
                h[~ok] = 0.0
                Zh = np.einsum("mij,mj->mi", Z, h)
                s = np.einsum("mi,mi->m", h, Zh) + R
                np.einsum("mi,mj->mij", Zh, Zh, out=T)
                T /= s[:, None, None]
                Z -= T
        acc += dt[j] * np.trace(Z[:, :3, :3], axis1=1, axis2=2)
    return acc / max(float(dt.sum()), 1e-12)
