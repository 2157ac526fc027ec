"""Where the UGV can drive within the planning horizon, and when it gets there.

The ground around the UGV is a square grid of spacing ``step`` centred on it; a cell is
free when the caller's test says so (outside the swept keep-out zone, the obstacles with
their margin, inside the geofence).  Free cells are joined to their eight neighbours (a
diagonal only where both cells beside it are free too: no squeezing between two corners)
and :func:`scipy.sparse.csgraph.dijkstra` gives every cell's shortest path from the UGV
within the reach -- the obstacles and the zone walked round, not cut through.  A cell's
path is its chain of predecessors, unrolled for all cells at once (one array step per hop,
never a loop over cells).

Time along a path (:func:`positions_at`): the UGV drives at ``speed`` and turns in place at
``turn_rate`` -- a skid-steer rover's limits --, so a node is reached after the path's
length over the speed plus its turns (the first from the UGV's heading) over the turn rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))  # each undirected edge once


@lru_cache(maxsize=8)
def _grid(n: int) -> tuple[np.ndarray, tuple]:
    """Offsets ``(N, 2)`` (in cells, east then north) of a ``(2n+1)^2`` grid and, per
    neighbour direction, the index pairs ``(a, b)`` of its edges and the indices ``(c1, c2)``
    of the two cells a diagonal passes between (None for the straight ones)."""
    m = 2 * n + 1
    ii, jj = np.meshgrid(np.arange(m) - n, np.arange(m) - n, indexing="xy")
    off = np.column_stack((ii.ravel(), jj.ravel()))
    idx = np.arange(m * m).reshape(m, m)  # [north row, east column]
    pairs = []
    for dn, de in _NEIGHBOURS:
        r0, r1 = max(0, -dn), m - max(0, dn)
        c0, c1 = max(0, -de), m - max(0, de)
        a = idx[r0:r1, c0:c1].ravel()
        b = idx[r0 + dn : r1 + dn, c0 + de : c1 + de].ravel()
        side = None
        if dn and de:
            side = (idx[r0 + dn : r1 + dn, c0:c1].ravel(), idx[r0:r1, c0 + de : c1 + de].ravel())
        pairs.append((a, b, float(np.hypot(dn, de)), side))
    off.setflags(write=False)
    return off, tuple(pairs)


@dataclass(frozen=True, slots=True, eq=False)
class Reach:
    """The cells the UGV can reach: positions ``cells_en_m`` ``(M, 2)``, path lengths
    ``dist_m`` ``(M,)`` and paths ``chain_en_m`` ``(M, K + 1, 2)`` from the UGV (index 0) to
    the cell (index K; a short path starts with repeats of the UGV's position).  Row 0 is
    the UGV's own position."""

    cells_en_m: np.ndarray
    dist_m: np.ndarray
    chain_en_m: np.ndarray


def reachable(start_en_m, free, reach_m: float, step_m: float) -> Reach:
    """Every cell within path length ``reach_m`` of ``start_en_m`` through free cells;
    ``free(points (N, 2)) -> (N,) bool`` (the UGV's own cell counts as free)."""
    p = np.asarray(start_en_m, dtype=float)[:2]
    n = int(np.ceil(reach_m / step_m))
    off, pairs = _grid(n)
    pts = p + off * step_m
    centre = len(off) // 2
    ok = np.asarray(free(pts), dtype=bool).copy()
    ok[centre] = True
    rows, cols, w = [], [], []
    for a, b, length, side in pairs:
        keep = ok[a] & ok[b]
        if side is not None:
            keep &= ok[side[0]] & ok[side[1]]
        rows.append(a[keep])
        cols.append(b[keep])
        w.append(np.full(int(keep.sum()), length * step_m))
    N = len(off)
    graph = csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), (N, N))
    dist, pred = dijkstra(graph, directed=False, indices=centre, return_predecessors=True,
                          limit=reach_m + 1e-9)  # fmt: skip
    sel = np.flatnonzero(np.isfinite(dist))
    sel = np.concatenate(([centre], sel[sel != centre]))
    # unroll every path at once: hop back through the predecessors, one array step a hop
    K = int(np.ceil(reach_m / step_m)) + 1
    chain = np.empty((len(sel), K + 1), dtype=np.int64)
    cur = sel.copy()
    for k in range(K, -1, -1):
        chain[:, k] = cur
        back = pred[cur]
        cur = np.where(back >= 0, back, cur)
    return Reach(pts[sel], dist[sel], pts[chain])


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.mod(a + np.pi, 2.0 * np.pi) - np.pi


def positions_at(
    reach: Reach,
    times_s: np.ndarray,
    speed_mps: float,
    turn_rate_rps: float,
    heading_rad: float | None = None,
) -> np.ndarray:
    """Where the UGV is at ``times_s`` ``(J,)`` on each path ``(M, J, 2)`` (module
    docstring): driving at ``speed_mps``, turning in place at ``turn_rate_rps`` (inf: no
    limit), the first turn from ``heading_rad`` (None: free); it stays at the path's end."""
    X = reach.chain_en_m  # (M, K+1, 2)
    hop = np.diff(X, axis=1)  # (M, K, 2)
    length = np.hypot(hop[..., 0], hop[..., 1])
    moving = length > 1e-9
    psi0 = 0.0 if heading_rad is None else float(heading_rad)
    # a hop that does not move keeps the heading before it (padding comes first, so the
    # first real hop turns from psi0)
    head = np.where(moving, np.arctan2(hop[..., 1], hop[..., 0]), psi0)
    first = np.argmax(moving, axis=1)
    prev = np.concatenate((np.full((len(X), 1), psi0), head[:, :-1]), axis=1)
    turn = np.abs(_wrap(head - prev)) * moving
    if heading_rad is None:  # no first turn to pay for
        turn[np.arange(len(X)), first] = 0.0
    t_turn = turn / turn_rate_rps if np.isfinite(turn_rate_rps) else np.zeros_like(turn)
    t_move = length / speed_mps
    t_end = np.cumsum(t_turn + t_move, axis=1)  # time at the end of each hop
    tq = np.asarray(times_s, dtype=float)
    # the hop under way at each time: the first whose end is not passed yet, found for
    # every row at once by one search of the rows laid end to end (each row's times offset
    # past the previous row's: the whole array stays sorted)
    M, K = t_end.shape
    span = float(max(t_end[:, -1].max(), tq.max())) + 1.0
    base = np.arange(M)[:, None] * span
    flat = (t_end + base).ravel()
    k = np.searchsorted(flat, (tq[None, :] + base).ravel(), side="right").reshape(M, -1)
    k = k - np.arange(M)[:, None] * K  # (M, J) in [0, K]
    # the hop under way, as flat indices into the (M, K) arrays (one gather each)
    at = np.minimum(k, K - 1) + np.arange(M)[:, None] * K
    tt, tm = t_turn.ravel()[at], t_move.ravel()[at]
    ts = t_end.ravel()[at] - tt - tm + tt  # the hop's start, then its turn
    frac = np.where(tm > 0, np.clip((tq[None, :] - ts) / np.maximum(tm, 1e-12), 0, 1), 0)
    frac = np.where(k >= K, 1.0, frac)
    return X[:, :-1].reshape(M * K, 2)[at] + frac[..., None] * hop.reshape(M * K, 2)[at]


def point_along(chain_en_m: np.ndarray, dist_m: float) -> np.ndarray:
    """The point ``(2,)`` at path length ``dist_m`` along one chain ``(K + 1, 2)`` (its end
    if shorter)."""
    hop = np.diff(chain_en_m, axis=0)
    length = np.hypot(hop[:, 0], hop[:, 1])
    cum = np.concatenate(([0.0], np.cumsum(length)))
    if dist_m >= cum[-1]:
        return chain_en_m[-1].copy()
    k = int(np.searchsorted(cum, dist_m, side="right") - 1)
    f = (dist_m - cum[k]) / length[k] if length[k] > 0 else 0.0
    return chain_en_m[k] + f * hop[k]
