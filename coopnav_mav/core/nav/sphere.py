"""The range's sphere, applied exactly to the running filter's Gaussian when it reports.

A *free* curvature track (:mod:`.uwb`) leaves the curvature ``c`` of the range without a
prior: the running filter keeps ``y = u . d + c`` (exactly linear, ``u`` the track's line of
sight, ``d`` the UAV's position relative to the true anchor), so its ranges inform only
what changes between them and its along-range knowledge is the satellites'.  What they
leave out is the identity that defines ``c``::

    c = |d| - u . d            (>= 0: the sphere |d| = u . d + c)

It is nonlinear (its Gaussian approximations are what the UWB study measured failing: a start
three sigma off across the line of sight makes the curvature a six-sigma value), and it is
static, so it can be applied *once*, to the running filter's Gaussian, whenever a solution
is reported, and never fed back (the next report applies it again to a Gaussian that has
not counted it).  The reported solution is then the exact posterior of that Gaussian and
the identity: with ``z = (e_d, dc)`` (3 + 1, the error of ``d`` and of ``c``; ``N(0, S)``
under the running filter) restricted to ``c_bar + dc = |d_hat + e_d| - u . (d_hat + e_d)``,

    p(e_d) ~ N((e_d, |d_hat + e_d| - u . (d_hat + e_d) - c_bar); 0, S)

Along a ray ``d = r n`` (``n`` a unit direction from the anchor) both arguments are affine in
``r`` -- ``z(r) = r v - b``, ``v = (n, 1 - u . n)``, ``b = (d_hat, c_bar)`` -- so the radial
integral is a Gaussian's: precision ``alpha = v^T S^-1 v``, peak ``r0 = v^T S^-1 b / alpha``,
weight ``exp(-q(r0) / 2) r0^2 alpha^-1/2 dOmega`` (the ``r^2`` of the volume element taken at
the peak: the radial spread is the range's, centimetres against a hundred metres).  The
directions are a quadrature of the sphere (:func:`directions`): a whitened grid of the
prior's cross-range spread projected from the tangent plane (gnomonic) when that spread is
small against the range, else a Fibonacci lattice of the whole sphere.  An optional prior
against the UAV being below its UGV (``below_penalty``, the navigator's mirror penalty)
weights the directions below the anchor.

The whole state then follows linearly, exact in its first two moments because ``x | z`` is
Gaussian (:func:`condition`): ``dx = A mu``, ``P' = P - A (S - Sigma) A^T``, ``A = P_xz S^-1``.
"""

from __future__ import annotations

import math

import numpy as np

GRID_SIGMAS = 7.0
"""Half-width of the local grid, in sigmas of the prior's cross-range spread."""
GRID_N = 49
"""Nodes per axis of the local grid (a spacing of 0.29 sigma)."""
LOCAL_SPAN = 2.5
"""The local grid is used while its half-width is below this many ranges (gnomonic
projection stays well inside the hemisphere); beyond it, the whole sphere."""
FIBONACCI_N = 20000
"""Directions of the whole-sphere lattice (0.025 rad apart: 2.5 m at 100 m)."""
FAR_SIGMAS = 8.0
"""The whole sphere is also used when the prior reaches the anchor's far side: the point
opposite ``d_hat`` (``-d_hat``) within this many sigmas of it (a three-satellite ridge
through the anchor cuts the sphere on both sides)."""


def _tangent_basis(u0: np.ndarray) -> np.ndarray:
    """(3, 2): two unit vectors perpendicular to ``u0`` and to each other."""
    a = np.array([1.0, 0.0, 0.0]) if abs(u0[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u0, a)
    e1 /= np.linalg.norm(e1)
    return np.column_stack((e1, np.cross(u0, e1)))


def fibonacci_sphere(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(dirs (n, 3), dOmega (n,))``: a Fibonacci lattice of unit vectors, equal areas."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = math.pi * (1.0 + math.sqrt(5.0)) * i
    s = np.sqrt(1.0 - z * z)
    return np.column_stack((s * np.cos(phi), s * np.sin(phi), z)), np.full(n, 4.0 * math.pi / n)


def directions(d_hat: np.ndarray, P_dd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(dirs (N, 3), dOmega (N,))``: unit directions from the anchor and their solid
    angles (sr), covering the prior ``N(d_hat, P_dd)`` of the relative position (module
    docstring).  The gnomonic map ``p = rho u0 + B t`` of tangent-plane points ``t = L z``
    (``L L^T`` the cross-range covariance, ``z`` a square grid) has ``dOmega = rho dA /
    |p|^3``."""
    rho = float(np.linalg.norm(d_hat))
    u0 = d_hat / rho
    B = _tangent_basis(u0)
    C = B.T @ P_dd @ B
    lam = np.linalg.eigvalsh(C)
    far = 2.0 * d_hat  # from the prior's mean to the anchor's far side
    if not (
        lam[0] > 0.0
        and GRID_SIGMAS * math.sqrt(lam[-1]) < LOCAL_SPAN * rho
        and far @ np.linalg.solve(P_dd, far) > FAR_SIGMAS**2
    ):
        return fibonacci_sphere(FIBONACCI_N)
    L = np.linalg.cholesky(C)
    g = np.linspace(-GRID_SIGMAS, GRID_SIGMAS, GRID_N)
    dz = float(g[1] - g[0])
    Z = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    p = rho * u0 + (Z @ L.T) @ B.T
    pn = np.linalg.norm(p, axis=1)
    return p / pn[:, None], rho * abs(float(np.linalg.det(L))) * dz * dz / pn**3


def moments(
    d_hat: np.ndarray,
    c_bar: float,
    S: np.ndarray,
    u: np.ndarray,
    up: np.ndarray | None = None,
    below_m: float = 0.0,
    below_penalty: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """``(mu (4,), Sigma (4, 4))``: mean and covariance of ``z = (e_d, dc)``, ``N(0, S)``
    restricted to the sphere (module docstring); ``d_hat`` (ECEF, m) the running relative
    position, ``c_bar`` (m) its curvature, ``u`` the track's line of sight.  Directions more
    than ``below_m`` below the anchor (``up`` its unit up vector) carry the prior penalty
    ``below_penalty`` (-2 log odds).  Raises ``ValueError`` when no direction reaches the
    sphere (a degenerate input)."""
    d_hat = np.asarray(d_hat, dtype=float)
    u = np.asarray(u, dtype=float)
    n, d_om = directions(d_hat, S[:3, :3])
    S_inv = np.linalg.inv(S)
    V = np.column_stack((n, 1.0 - n @ u))
    b = np.append(d_hat, c_bar)
    VL = V @ S_inv
    alpha = np.einsum("ij,ij->i", VL, V)
    r0 = (VL @ b) / alpha
    Z0 = r0[:, None] * V - b
    q = np.einsum("ij,jk,ik->i", Z0, S_inv, Z0)
    ok = (r0 > 0.0) & (alpha > 0.0) & np.isfinite(q)
    lw = np.full(r0.size, -np.inf)
    lw[ok] = -0.5 * q[ok] + np.log(r0[ok] ** 2) - 0.5 * np.log(alpha[ok]) + np.log(d_om[ok])
    if up is not None and below_penalty > 0.0:
        lw[r0 * (n @ np.asarray(up, dtype=float)) < -below_m] -= 0.5 * below_penalty
    if not np.any(np.isfinite(lw)):
        raise ValueError("no direction reaches the range's sphere")
    w = np.exp(lw - np.max(lw))
    w /= w.sum()
    mu = w @ Z0
    D = Z0 - mu
    # spread between directions plus each ray's own radial spread (v v^T / alpha)
    Sig = (D * w[:, None]).T @ D + (V * (w / alpha)[:, None]).T @ V
    return mu, 0.5 * (Sig + Sig.T)


def apply(
    P: np.ndarray,
    dx: np.ndarray,
    Hz: np.ndarray,
    W: np.ndarray,
    d_hat: np.ndarray,
    c_bar: float,
    u: np.ndarray,
    up: np.ndarray | None = None,
    below_m: float = 0.0,
    below_penalty: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(dx', P', mu, Sigma)``: one track's sphere applied to the Gaussian ``N(dx, P)`` of
    the error state (``dx`` where earlier tracks' spheres moved its mean): ``z = Hz x + w``
    (``w``'s covariance ``W`` on the position rows), its prior ``S``, the moments of
    :func:`moments` about the moved mean, then :func:`condition`.  Raises as
    :func:`moments` does."""
    S = Hz @ P @ Hz.T
    S[:3, :3] += W
    z0 = Hz @ dx
    mu, Sig = moments(d_hat + z0[:3], c_bar + z0[3], S, u, up, below_m, below_penalty)
    ddx, Pn = condition(P, Hz, S, mu, Sig)
    return dx + ddx, Pn, mu, Sig


def condition(
    P: np.ndarray, Hz: np.ndarray, S: np.ndarray, mu: np.ndarray, Sig: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(dx (n,), P' (n, n))``: the whole error state given ``z = Hz x + w`` has mean
    ``mu`` and covariance ``Sigma`` (``S`` its prior covariance, ``w``'s included): ``x | z``
    is Gaussian, so ``dx = A mu`` and ``P' = P - A (S - Sigma) A^T``, ``A = P Hz^T S^-1``."""
    A = np.linalg.solve(S, Hz @ P).T
    Pn = P - A @ (S - Sig) @ A.T
    return A @ mu, 0.5 * (Pn + Pn.T)
