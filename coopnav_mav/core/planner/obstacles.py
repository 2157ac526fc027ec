"""Obstacles: polygons (E, N metres, a map's building footprints) the UGV must keep out of,
by a margin -- its own navigation error and the planner's cell size -- since it steers on
its estimate and a building's wall stops it (:mod:`sitl_sim.ugv`).

The tests are :mod:`.geofence`'s (one polygon each), applied to every obstacle: a map holds
a few tens of footprints, the candidates are vectorised.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopnav_mav.core.planner import geofence


def clear(points_en_m: np.ndarray, polygons: Sequence[np.ndarray], margin_m: float) -> np.ndarray:
    """True where a point ``(M, 2+)`` is outside every polygon by more than ``margin_m``."""
    P = np.atleast_2d(np.asarray(points_en_m, dtype=float))[:, :2]
    ok = np.ones(len(P), dtype=bool)
    for poly in polygons:
        lo, hi = poly.min(axis=0) - margin_m, poly.max(axis=0) + margin_m
        near = np.all((P >= lo) & (P <= hi), axis=1)  # only these can be in or near it
        if not near.any():
            continue
        Q = P[near]
        bad = geofence.inside_polygon(Q, poly) | (
            geofence.distance_to_boundary(Q, poly) <= margin_m
        )
        ok[np.flatnonzero(near)[bad]] = False
    return ok


def crossed(start_en_m, ends_en_m: np.ndarray, polygons: Sequence[np.ndarray]) -> np.ndarray:
    """True where the straight move from ``start`` to each end ``(M, 2+)`` meets a polygon."""
    E = np.atleast_2d(np.asarray(ends_en_m, dtype=float))[:, :2]
    out = np.zeros(len(E), dtype=bool)
    for poly in polygons:
        out |= geofence.segments_cross_boundary(start_en_m, E, poly)
        out |= geofence.inside_polygon(E, poly)
    return out
