"""Dilution of precision, GNSS-only and augmented with UWB ranges (paper Eq. 1-6, 9, 13).

Geometry matrix, one row per satellite (ENU position columns, one clock column per GNSS
system for the inter-system offsets)::

    G_i = [-u_i^T, 1_{sys(i)}]          u_i: unit LOS receiver -> satellite, ENU

and one row per UWB range to a ranging source on the ground, which has no clock term::

    G_uwb = [w * u_uwb^T, 0 ... 0]      u_uwb = (r_uav - r_ugv) / ||r_uav - r_ugv||   (Eq. 13)

with ``w = 1 / uwb_sigma_ratio`` and ``uwb_sigma_ratio = sigma_uwb / sigma_URE`` (1 by default:
the paper's unweighted case).  ``H = (G^T G)^-1`` and ``PDOP = sqrt(H11 + H22 + H33)``
(Eq. 5-6); HDOP uses the east/north block, VDOP the up entry, TDOP the first clock column
(the reference system's clock); GDOP the whole trace.

Batched augmented PDOP (the planner's hot path): adding one row ``a`` to ``G`` is a rank-1
update of the normal matrix, so by Sherman-Morrison

    H' = H - (H a)(H a)^T / (1 + a^T H a)
    PDOP'^2 = tr(H_pp) - ||(H a)_p||^2 / (1 + a^T H a)

which for M candidates is a few (M, k) array operations instead of M inverses.  Where
``G^T G`` itself is singular (fewer than k satellites, coplanar lines of sight) the UWB row can
make the problem solvable, so we fall back to a batched inverse of ``G^T G + a a^T``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

COND_MAX = 1e10
"""Normal matrices with a larger condition number are treated as singular (DOP = inf)."""


@dataclass(frozen=True, slots=True)
class DopResult:
    """DOP values; ``ok`` False means the geometry is degenerate and every DOP is inf."""

    gdop: float
    pdop: float
    hdop: float
    vdop: float
    tdop: float
    ok: bool = True
    reason: str = ""

    def as_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in ("gdop", "pdop", "hdop", "vdop", "tdop")}


_INF = float("inf")


def _bad(reason: str) -> DopResult:
    return DopResult(_INF, _INF, _INF, _INF, _INF, ok=False, reason=reason)


def clock_columns(systems: Sequence[str] | None, n: int) -> tuple[np.ndarray, tuple[str, ...]]:
    """One-hot ``(n, n_sys)`` clock block and the system order (first seen first)."""
    if systems is None:
        return np.ones((n, 1)), ("G",)
    sys_arr = [s[0] for s in systems]
    if len(sys_arr) != n:
        raise ValueError(f"{len(sys_arr)} system labels for {n} lines of sight")
    order = tuple(dict.fromkeys(sys_arr))
    idx = np.array([order.index(s) for s in sys_arr], dtype=int)
    block = np.zeros((n, len(order)))
    block[np.arange(n), idx] = 1.0
    return block, order


def geometry_matrix(u_los_enu: np.ndarray, systems: Sequence[str] | None = None) -> np.ndarray:
    """``G`` (N, 3 + n_sys) from unit LOS vectors (receiver -> satellite, ENU).

    ``systems`` gives each row's system letter (or a satellite id such as ``'E11'``); None
    means one shared clock."""
    u = np.atleast_2d(np.asarray(u_los_enu, dtype=float))
    clk, _ = clock_columns(systems, u.shape[0])
    return np.hstack((-u, clk))


def uwb_rows(u_uwb_enu: np.ndarray, n_cols: int, uwb_sigma_ratio: float = 1.0) -> np.ndarray:
    """UWB geometry rows ``[u / ratio, 0...]`` (M, n_cols) for unit vectors UGV -> UAV."""
    u = np.atleast_2d(np.asarray(u_uwb_enu, dtype=float))
    rows = np.zeros((u.shape[0], n_cols))
    rows[:, :3] = u / float(uwb_sigma_ratio)
    return rows


def uwb_unit_vectors(pos_uav_enu_m: np.ndarray, pos_ugv_enu_m: np.ndarray) -> np.ndarray:
    """Eq. 13: unit vectors from each UGV position ``(M, 3)`` to the UAV ``(3,)``."""
    d = np.asarray(pos_uav_enu_m, dtype=float) - np.atleast_2d(pos_ugv_enu_m)
    n = np.sqrt(np.einsum("ij,ij->i", d, d))
    with np.errstate(invalid="ignore", divide="ignore"):
        return d / n[:, None]


def normal_inverse(G: np.ndarray) -> tuple[np.ndarray | None, str]:
    """``(G^T G)^-1`` or (None, reason) when it does not exist numerically.

    One symmetric eigendecomposition gives both the conditioning test (eigenvalue spread
    against ``COND_MAX``) and the inverse ``V diag(1/lambda) V^T``, cheaper than the SVD
    behind ``np.linalg.cond`` followed by ``np.linalg.inv``."""
    G = np.atleast_2d(np.asarray(G, dtype=float))
    n, k = G.shape
    if not np.all(np.isfinite(G)):
        return None, "non-finite geometry"
    if n < k:
        return None, f"too few observations ({n} rows for {k} unknowns)"
    ev, V = np.linalg.eigh(G.T @ G)
    if ev[0] <= ev[-1] / COND_MAX:
        return None, "singular geometry (lines of sight degenerate, e.g. coplanar)"
    return (V / ev) @ V.T, ""


def dops_from_H(H: np.ndarray) -> DopResult:
    d = np.diag(H)
    if np.any(d < 0):
        return _bad("negative variance (numerically singular geometry)")
    return DopResult(
        gdop=float(np.sqrt(d.sum())),
        pdop=float(np.sqrt(d[:3].sum())),
        hdop=float(np.sqrt(d[:2].sum())),
        vdop=float(np.sqrt(d[2])),
        tdop=float(np.sqrt(d[3])) if d.size > 3 else 0.0,
    )


def dops(G: np.ndarray) -> DopResult:
    """All DOPs of a geometry matrix whose position columns are ENU."""
    H, reason = normal_inverse(G)
    if H is None:
        return _bad(reason)
    return dops_from_H(H)


def dops_from_los(u_los_enu: np.ndarray, systems: Sequence[str] | None = None) -> DopResult:
    """DOPs straight from lines of sight (receiver -> satellite, ENU)."""
    u = np.atleast_2d(np.asarray(u_los_enu, dtype=float))
    if u.shape[0] == 0:
        return _bad("no satellites")
    return dops(geometry_matrix(u, systems))


def augmented_pdop_batch(
    G: np.ndarray,
    u_uwb_enu: np.ndarray,
    uwb_sigma_ratio: float = 1.0,
    H: np.ndarray | None = None,
) -> np.ndarray:
    """PDOP of ``G`` augmented with one UWB row, for each of M unit vectors ``(M, 3)``.

    Returns ``(M,)``; inf where even the augmented geometry is singular or ``u`` is not
    finite.  ``H`` may pass a precomputed ``(G^T G)^-1`` (from :func:`normal_inverse`)."""
    G = np.atleast_2d(np.asarray(G, dtype=float))
    u = np.atleast_2d(np.asarray(u_uwb_enu, dtype=float))
    if H is None:
        H, _ = normal_inverse(G)
    if H is None:
        return _augmented_pdop_inverse(G, u, 1.0 / float(uwb_sigma_ratio))
    x, y, z = np.ascontiguousarray(u.T)
    return _pdop_rank1(H, x, y, z, uwb_sigma_ratio)


def _pdop_rank1(H: np.ndarray, x, y, z, uwb_sigma_ratio: float) -> np.ndarray:
    """Augmented PDOP for range directions with components ``x, y, z`` (M,), any length.

    Only the position block of H matters because the UWB row has no clock entries:
    with ``a = w d/|d|``, ``(H a)_p = w H_pp d/|d|``, so

        PDOP^2 = tr(H_pp) - w^2 d^T H_pp^2 d / (d^T d + w^2 d^T H_pp d)

    The three quadratic forms come from the six products ``d_i d_j`` (contiguous columns)
    times a (3, 6) coefficient matrix: one small matmul instead of strided (M, 3) einsums."""
    w2 = 1.0 / float(uwb_sigma_ratio) ** 2
    Hpp = H[:3, :3]
    coef = np.empty((3, 6))
    for row, Q in enumerate((np.eye(3), Hpp, Hpp @ Hpp)):
        coef[row] = (Q[0, 0], Q[1, 1], Q[2, 2], 2 * Q[0, 1], 2 * Q[0, 2], 2 * Q[1, 2])
    prods = np.empty((6, x.size))
    np.multiply(x, x, out=prods[0])
    np.multiply(y, y, out=prods[1])
    np.multiply(z, z, out=prods[2])
    np.multiply(x, y, out=prods[3])
    np.multiply(x, z, out=prods[4])
    np.multiply(y, z, out=prods[5])
    n2, q, s = coef @ prods
    with np.errstate(invalid="ignore", divide="ignore"):
        pdop2 = np.trace(Hpp) - w2 * s / (n2 + w2 * q)
    out = np.sqrt(np.maximum(pdop2, 0.0))
    out[~(n2 > 0)] = np.inf  # a candidate on top of the UAV, or NaN input
    return out


def _augmented_pdop_inverse(G: np.ndarray, u: np.ndarray, w: float) -> np.ndarray:
    """Fallback: batched inverse of ``G^T G + a a^T`` where ``G^T G`` is singular."""
    k = G.shape[1]
    A0 = G.T @ G
    a = np.zeros((u.shape[0], k))
    a[:, :3] = w * u
    finite = np.all(np.isfinite(a), axis=1)
    a[~finite] = 0.0
    A = A0[None, :, :] + a[:, :, None] * a[:, None, :]
    out = np.full(u.shape[0], np.inf)
    cond = np.linalg.cond(A)
    good = finite & np.isfinite(cond) & (cond < COND_MAX)
    if np.any(good):
        Hi = np.linalg.inv(A[good])
        out[good] = np.sqrt(np.maximum(np.trace(Hi[:, :3, :3], axis1=1, axis2=2), 0.0))
    return out


def augmented_pdop_grid(
    G: np.ndarray,
    pos_uav_enu_m: np.ndarray,
    pos_ugv_enu_m: np.ndarray,
    uwb_sigma_ratio: float = 1.0,
    H: np.ndarray | None = None,
) -> np.ndarray:
    """Augmented PDOP for a ranging source at each of M candidate UGV positions (ENU).

    ``H`` may pass a precomputed ``(G^T G)^-1`` (the planner reuses it across candidates)."""
    G = np.atleast_2d(np.asarray(G, dtype=float))
    uav = np.asarray(pos_uav_enu_m, dtype=float)
    ugv = np.atleast_2d(np.asarray(pos_ugv_enu_m, dtype=float))
    # columns straight from the strided (M, 3) input: one pass, contiguous results
    x, y, z = uav[0] - ugv[:, 0], uav[1] - ugv[:, 1], uav[2] - ugv[:, 2]
    if H is None:
        H, _ = normal_inverse(G)
    if H is None:
        return augmented_pdop_batch(G, uwb_unit_vectors(uav, ugv), uwb_sigma_ratio)
    return _pdop_rank1(H, x, y, z, uwb_sigma_ratio)


def ground_grid(size_m: float, step_m: float, center_en_m=(0.0, 0.0), up_m: float = 0.0):
    """Square ENU grid of side ``size_m`` (inclusive ends), ``(M, 3)`` with constant up."""
    half = size_m / 2.0
    n = int(round(size_m / step_m)) + 1
    ax = np.linspace(-half, half, n)
    e, nn = np.meshgrid(ax + center_en_m[0], ax + center_en_m[1], indexing="xy")
    return np.column_stack((e.ravel(), nn.ravel(), np.full(e.size, float(up_m))))
