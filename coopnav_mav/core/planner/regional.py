"""Regionally optimal strategy (paper 3.3.2, Eq. 18-23).

The objective is evaluated on a square ground grid centred on the UAV (50 m x 50 m at 1 m,
2601 cells by default), the least cell is the target (Eq. 18), and the UGV takes one step of
at most ``d`` toward it::

    dE = E_target - E_k,  dN = N_target - N_k,  psi = atan2(dN, dE)
    E_{k+1} = E_k + min(d, |dr|) cos(psi),  N_{k+1} = N_k + min(d, |dr|) sin(psi)

Eq. 19-20 as printed take current minus target, which points away from the target; this is
the intent (toward it), and the step stops on the target instead of overshooting it.  The
paper's grid (corners 35 m out) lies wholly inside its 70 m keep-out zone, so the target is
always inside the zone: the UGV drives to the boundary and then slides along it (Fig. 11).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from coopnav_mav.core import dop


@lru_cache(maxsize=16)
def grid_offsets(size_m: float, step_m: float) -> np.ndarray:
    """``(M, 2)`` east/north offsets of the grid cells from its centre; read-only."""
    g = dop.ground_grid(size_m, step_m)[:, :2].copy()
    g.setflags(write=False)
    return g


def regional_candidates(
    pos_uav_enu_m: np.ndarray, ground_up_m: float, size_m: float, step_m: float
) -> np.ndarray:
    """``(M, 3)`` grid cells centred under the UAV at the UGV's ground height."""
    off = grid_offsets(float(size_m), float(step_m))
    cands = np.empty((off.shape[0], 3))
    cands[:, :2] = off + np.asarray(pos_uav_enu_m, dtype=float)[:2]
    cands[:, 2] = ground_up_m
    return cands


def step_toward(pos_en_m: np.ndarray, target_en_m: np.ndarray, d_m: float) -> np.ndarray:
    """Eq. 19-23 with the intended sign: at most ``d`` from ``pos`` toward ``target``."""
    p = np.asarray(pos_en_m, dtype=float)[:2]
    v = np.asarray(target_en_m, dtype=float)[:2] - p
    dist = float(np.hypot(*v))
    if dist <= 0.0:
        return p.copy()
    psi = np.arctan2(v[1], v[0])  # Eq. 21
    s = min(d_m, dist)
    return p + s * np.array([np.cos(psi), np.sin(psi)])  # Eq. 22-23
