"""Geofence: a simple polygon (E, N metres, vertices in order, implicitly closed) that the
UGV must stay inside.

Hand-written rather than taken from matplotlib.path or shapely: the core stays numpy-only
(matplotlib is a plotting dependency, shapely is not one at all), and the planner needs the
three tests below vectorised over its candidates, which is a few broadcast lines each.
"""

from __future__ import annotations

import numpy as np


def _edges(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(poly, dtype=float)
    return a, np.roll(a, -1, axis=0)


def inside_polygon(points_en_m: np.ndarray, poly_en_m: np.ndarray) -> np.ndarray:
    """Even-odd (ray casting toward +E) point-in-polygon for ``(M, 2+)`` points -> ``(M,)``.

    A point on an edge may fall either way; the planner never relies on boundary points."""
    P = np.atleast_2d(np.asarray(points_en_m, dtype=float))[:, :2]
    a, b = _edges(poly_en_m)
    x, y = P[:, 0:1], P[:, 1:2]  # (M, 1) against (N,) edges
    straddle = (a[:, 1] > y) != (b[:, 1] > y)
    dy = b[:, 1] - a[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / dy
    hits = straddle & (x < x_cross)
    return (np.count_nonzero(hits, axis=1) % 2) == 1


def distance_to_boundary(points_en_m: np.ndarray, poly_en_m: np.ndarray) -> np.ndarray:
    """Distance from each point ``(M, 2+)`` to the nearest polygon edge ``(M,)`` (metres)."""
    P = np.atleast_2d(np.asarray(points_en_m, dtype=float))[:, :2]
    a, b = _edges(poly_en_m)
    ab = b - a  # (N, 2)
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    ap = P[:, None, :] - a[None, :, :]  # (M, N, 2)
    t = np.clip(np.einsum("mnk,nk->mn", ap, ab) / ab2, 0.0, 1.0)
    closest = a[None, :, :] + t[:, :, None] * ab[None, :, :]
    d = np.linalg.norm(P[:, None, :] - closest, axis=2)
    return d.min(axis=1)


def segments_cross_boundary(
    start_en_m: np.ndarray, ends_en_m: np.ndarray, poly_en_m: np.ndarray
) -> np.ndarray:
    """Whether the segment from ``start`` to each end ``(M, 2+)`` meets a polygon edge.

    Touching counts as meeting (conservative).  Needed because a non-convex fence can have
    both ends of a step inside while the step itself cuts a corner outside."""
    s = np.asarray(start_en_m, dtype=float)[:2]
    E = np.atleast_2d(np.asarray(ends_en_m, dtype=float))[:, :2]
    a, b = _edges(poly_en_m)

    def orient(p0, p1, p2):  # sign of the z cross product (p1 - p0) x (p2 - p0)
        return (p1[..., 0] - p0[..., 0]) * (p2[..., 1] - p0[..., 1]) - (p1[..., 1] - p0[..., 1]) * (
            p2[..., 0] - p0[..., 0]
        )

    S = np.broadcast_to(s, E.shape)[:, None, :]  # (M, 1, 2)
    Em = E[:, None, :]
    A, B = a[None, :, :], b[None, :, :]  # (1, N, 2)
    o1 = orient(S, Em, A)
    o2 = orient(S, Em, B)
    o3 = orient(A, B, S)
    o4 = orient(A, B, Em)
    cross = (o1 * o2 <= 0.0) & (o3 * o4 <= 0.0)
    # Collinear, non-overlapping pieces pass the sign test; reject them by bounding boxes.
    lo = np.minimum(S, Em)
    hi = np.maximum(S, Em)
    elo = np.minimum(A, B)
    ehi = np.maximum(A, B)
    overlap = np.all((lo <= ehi) & (elo <= hi), axis=2)
    return np.any(cross & overlap, axis=1)
