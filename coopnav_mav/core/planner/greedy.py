"""Locally greedy strategy (paper 3.3.1, Eq. 12-14).

Candidates on a circle of radius ``d`` around the UGV at ``n`` headings on [0, 2 pi)
(Eq. 12, ENU, heading counter-clockwise from east; the printed ``[0, ..., 2 pi]`` would
count the east candidate twice)::

    r_l = [E_k + d cos(psi_l), N_k + d sin(psi_l), U_k],   psi_l = 2 pi l / n

The UAV's augmented objective is evaluated at each from its current best estimate (Eq. 13)
and the UGV goes to the least (Eq. 14); the keep-out rule then applies.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=16)
def heading_units(n_headings: int) -> np.ndarray:
    """``(n, 2)`` unit (east, north) vectors at ``psi_l = 2 pi l / n``; read-only."""
    psi = 2.0 * np.pi * np.arange(n_headings) / n_headings
    u = np.column_stack((np.cos(psi), np.sin(psi)))
    u.setflags(write=False)
    return u


def greedy_candidates(pos_ugv_enu_m: np.ndarray, d_m: float, n_headings: int) -> np.ndarray:
    """Eq. 12: ``(n, 3)`` candidate UGV positions at the UGV's ground height."""
    p = np.asarray(pos_ugv_enu_m, dtype=float)
    cands = np.empty((n_headings, 3))
    cands[:, :2] = p[:2] + d_m * heading_units(n_headings)
    cands[:, 2] = p[2]
    return cands
