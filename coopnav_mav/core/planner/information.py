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
   line of sight it curves by ``c = |d_perp|^2 / (2 rho)``.  Under ``d ~ N(0, Q)``,
   ``var c = tr((Pi Q Pi)^2) / (2 rho^2)`` with ``Pi = I - u u^T`` (Gelb's second-order
   term), and ``tr((Pi Q Pi)^2) = tr(Q^2) - 2 u^T Q^2 u + (u^T Q u)^2``.  ``Q`` is the
   relative-position covariance *after the range's linear part* (``Q - Q u u^T Q / (u^T Q
   u + sigma^2)``), not before: the filter applies the range's sphere exactly and takes
   its curvature for Gaussian only under that posterior (its tie test), so a spread the
   range itself pins costs nothing.  That matters when the UAV sees three or four
   satellites: its covariance is a ridge hundreds of metres long, the prior's ``var c``
   would be hundreds of metres at any useful distance and would push the UGV outward,
   where the range's component along the ridge -- what it is there for -- shrinks as
   ``1 / rho``; under the posterior the ridge is pinned wherever the range crosses it.
   Added to the range noise, it penalises short ranges only for what the range leaves
   across its line of sight.

4. *The sphere's second root.*  Along the satellites' weakest direction ``r`` (the GNSS-only
   covariance's largest axis, variance ``lambda``) the range's sphere is met twice: where
   the UAV is and ``s = -2 d . r`` further on (``d`` anchor to UAV).  Ranges from one place
   cannot tell the two apart, only the satellites can, by ``s^2 / lambda``; the navigator
   keeps both as hypotheses for a while, then the better one.  The wrong one is taken
   with probability ``q = w / (1 + w)``, ``w = exp(-s^2 / (2 lambda))``, and costs ``s^2``:
   ``q s^2`` joins the variance at every sample of the horizon
   (:func:`second_root_cost`).  With three or four satellites (a ridge of 100 m or more)
   this is the dominant term: ``s`` grows with the distance, so a UGV driving outward
   carries the UAV's error with it (the table's worst runs, a parked UGV at 300 m on a
   four-satellite seed: 91 m against 40 m at 75 m); with a sound sky ``w`` vanishes beyond
   a few tens of metres of ``s`` and the term with it.

The score of ``M`` candidates is a handful of ``(M, 6)`` array operations (one rank-1
update each, from the common ``Z_0``), no loop over candidates.
"""

from __future__ import annotations

import numpy as np

DEGENERATE_VAR_M2 = 1.0e4
"""The weak prior (per position axis and clock, m^2: (100 m)^2) the GNSS-only covariance
takes beside the satellites (:func:`.objective.gnss_cov`): with fewer than four, or four in
a line, the directions they do not see get this variance and the ones they do keep
theirs."""


def _rows(u: np.ndarray) -> np.ndarray:
    """``(M, 6)`` rows ``[u, -u]`` of a range on ``(dr, b)``."""
    return np.concatenate((u, -u), axis=1)


def relative_cov(Z: np.ndarray) -> np.ndarray:
    """Covariance of ``dr - b`` from the joint ``Z`` (6, 6)."""
    return Z[:3, :3] - Z[:3, 3:] - Z[3:, :3] + Z[3:, 3:]


def curvature_var(
    Q: np.ndarray, u: np.ndarray, rho_m: np.ndarray, white_var_m2: float = 0.0
) -> np.ndarray:
    """``var c = tr((Pi Q+ Pi)^2) / (2 rho^2)`` for each unit ``u`` (M, 3) and range ``rho``
    (M,), m^2 (module docstring, 3): ``Q+`` is ``Q`` (one (3, 3) or one per row (M, 3, 3))
    conditioned on the range's linear part ``u . d`` of white variance ``white_var_m2``."""
    Qm = np.broadcast_to(Q, (len(u), 3, 3)) if Q.ndim == 2 else Q
    Qu = np.einsum("mij,mj->mi", Qm, u)  # rows (Q u)^T, Q symmetric
    s = np.einsum("mi,mi->m", u, Qu) + white_var_m2
    s = np.where(s > 0.0, s, np.inf)  # no spread along u: nothing to condition on
    Qp = Qm - Qu[:, :, None] * Qu[:, None, :] / s[:, None, None]
    Qpu = np.einsum("mij,mj->mi", Qp, u)
    trQ2 = np.einsum("mij,mij->m", Qp, Qp)
    uQu = np.einsum("ij,ij->i", u, Qpu)
    uQ2u = np.einsum("ij,ij->i", Qpu, Qpu)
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
            R = sigma_range_m**2 + curvature_var(Q, u[None, :], np.array([r]), sigma_range_m**2)[0]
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
    R = sigma_range_m**2 + curvature_var(relative_cov(Z0), u, rho, sigma_range_m**2)
    h = _rows(u)
    Zh = h @ Z0  # rows (Z0 h)^T
    hZh = np.einsum("ij,ij->i", h, Zh)
    out = np.trace(Z0[:3, :3]) - np.einsum("ij,ij->i", Zh[:, :3], Zh[:, :3]) / (hZh + R)
    out[bad] = np.inf
    return out


def second_root_cost(d_enu_m: np.ndarray, ridge: tuple[np.ndarray, float]) -> np.ndarray:
    """``q s^2`` (m^2) for relative positions ``d`` (anchor to UAV, ``(..., 3)``): the
    expected cost of the sphere's second root along the satellites' weakest direction,
    ``ridge = (r (3,), lambda)`` (module docstring, 4; lambda inf: ``q = 1/2``)."""
    r, lam = ridge
    s = 2.0 * (np.asarray(d_enu_m, dtype=float) @ np.asarray(r, dtype=float))
    w = np.exp(-0.5 * s * s / lam)
    return w / (1.0 + w) * s * s


def second_root_now(pos_uav_enu_m, pos_ugv_enu_m, ridge) -> tuple[np.ndarray, float]:
    """The other place the UAV may be now, on its present range's sphere: ``(offset (3,)
    from its estimate, probability q)`` (module docstring, 4)."""
    r, lam = ridge
    r = np.asarray(r, dtype=float)
    d = np.asarray(pos_uav_enu_m, dtype=float) - np.asarray(pos_ugv_enu_m, dtype=float)
    s = -2.0 * float(d @ r)
    w = float(np.exp(-0.5 * s * s / lam))
    return s * r, w / (1.0 + w)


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
    ugv_now_enu_m: np.ndarray | None = None,
    ridge: tuple[np.ndarray, float] | None = None,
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
      ``dr - b_i`` then, after the range's linear part (it shrinks as the plan's ranges
      come in);

    and the score is ``sum_j dt_j (tr(Z_j[dr]) + a_j) / sum_j dt_j`` with ``a_j`` the second
    root's cost (:func:`second_root_cost`; of the UGVs in range, the smallest: another
    anchor's sphere does not pass through the first one's second root unless its own is as
    near).  One UGV whose position now is ``ugv_now_enu_m`` (``(3,)``): the estimate may
    itself be its present sphere's second root (:func:`second_root_now`, probability
    ``q_0``), so ``a_j`` is the cost at the estimate and at that other place, weighted
    ``1 - q_0`` and ``q_0`` -- a candidate's second root depends on where the UAV really
    is along the ridge.  ``ugv_enu_m``: ``(M, J, 3)`` for one UGV or ``(M, J, U, 3)``."""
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
    if ridge is None:  # the weakest direction of P_ss and its variance
        lam, V = np.linalg.eigh(np.asarray(P_ss_enu_m2, dtype=float))
        ridge = (V[:, -1], max(float(lam[-1]), 1e-12))
    amb = _second_roots(uav, U3, ridge, max_range_m)
    if U == 1 and ugv_now_enu_m is not None:
        off, q0 = second_root_now(uav[0], ugv_now_enu_m, ridge)
        amb = (1.0 - q0) * amb + q0 * _second_roots(uav + off, U3, ridge, max_range_m)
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
                white = s2 / n_rng
                R = white + curvature_var(Q, u, RHO1[j, i], white) / n_rng
                h[:] = 0.0
                h[:, :3] = u
                np.negative(u, out=h[:, b])
                h[~ok] = 0.0
                Zh = np.einsum("mij,mj->mi", Z, h)
                s = np.einsum("mi,mi->m", h, Zh) + R
                np.einsum("mi,mj->mij", Zh, Zh, out=T)
                T /= s[:, None, None]
                Z -= T
        acc += dt[j] * (np.trace(Z[:, :3, :3], axis1=1, axis2=2) + amb[:, j])
    return acc / max(float(dt.sum()), 1e-12)


def _second_roots(uav: np.ndarray, U3: np.ndarray, ridge, max_range_m: float):
    """``a_j`` of :func:`horizon_trace` ``(M, J)``: per plan and sample, the smallest second
    root's cost of the UGVs in range (0 with none in range: no sphere, no second root)."""
    M, J, U, _ = U3.shape
    amb = np.full((M, J), np.inf)
    for i in range(U):
        d = uav[None, :, :] - U3[:, :, i, :]  # (M, J, 3)
        inr = np.linalg.norm(d, axis=2) <= max_range_m
        amb = np.minimum(amb, np.where(inr, second_root_cost(d, ridge), np.inf))
    return np.where(np.isfinite(amb), amb, 0.0)
