"""The sky from one place at one time: satellites in view under a mask, their DOPs, and the
UWB-augmented PDOP for a ranging source at each point of a ground grid (paper Fig. 2, 6).

Pure computation behind ``coopnav sky``; the CLI, table and plots live in ``coopnav_mav.sky``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core import dop, frames
from coopnav_mav.core.masks import Mask


@dataclass(frozen=True, slots=True, eq=False)
class UgvGrid:
    """Augmented PDOP over a ground grid (ENU about the receiver; ground ``uav_height_m`` below)."""

    pos_enu_m: np.ndarray  # (M, 3)
    pdop: np.ndarray  # (M,)
    size_m: float
    step_m: float

    @property
    def best_index(self) -> int:
        return int(np.argmin(self.pdop))

    @property
    def worst_index(self) -> int:
        return int(np.argmax(np.where(np.isfinite(self.pdop), self.pdop, -np.inf)))


@dataclass(frozen=True, slots=True, eq=False)
class SkyView:
    t_gps_s: float
    rx_pos_ecef_m: np.ndarray
    sat_ids: tuple[str, ...]  # every satellite above the horizon
    az_rad: np.ndarray
    el_rad: np.ndarray
    sat_pos_ecef_m: np.ndarray
    in_view: np.ndarray  # bool: above the mask (and selected)
    dop: dop.DopResult
    grid: UgvGrid | None


def compute_sky(
    sat_ids: Sequence[str],
    sat_pos_ecef_m: np.ndarray,
    rx_pos_ecef_m: np.ndarray,
    t_gps_s: float,
    mask: Mask,
    keep: set[str] | None = None,
    ugv_grid: tuple[float, float] | None = None,
    uav_height_m: float = 30.0,
) -> SkyView:
    """Everything ``coopnav sky`` shows.  ``sat_pos_ecef_m`` rows may be NaN (no ephemeris)."""
    ids = np.asarray(sat_ids)
    pos = np.asarray(sat_pos_ecef_m, dtype=float)
    finite = np.all(np.isfinite(pos), axis=1)
    ids, pos = ids[finite], pos[finite]
    az, el, _ = frames.azel(pos, rx_pos_ecef_m) if len(pos) else (np.zeros(0),) * 3
    up = el > 0
    ids, pos, az, el = ids[up], pos[up], az[up], el[up]
    in_view = mask.visible(az, el)
    if keep is not None:
        in_view &= np.isin(ids, list(keep))
    u = frames.enu_from_azel(az[in_view], el[in_view])
    systems = [s[0] for s in ids[in_view]]
    result = dop.dops_from_los(u, systems) if len(u) else dop.dops_from_los(np.zeros((0, 3)))
    grid = None
    if ugv_grid is not None and len(u):
        size_m, step_m = ugv_grid
        cells = dop.ground_grid(size_m, step_m, up_m=-uav_height_m)
        G = dop.geometry_matrix(u, systems)
        grid = UgvGrid(cells, dop.augmented_pdop_grid(G, np.zeros(3), cells), size_m, step_m)
    return SkyView(
        t_gps_s=float(t_gps_s),
        rx_pos_ecef_m=np.asarray(rx_pos_ecef_m, dtype=float),
        sat_ids=tuple(str(s) for s in ids),
        az_rad=az,
        el_rad=el,
        sat_pos_ecef_m=pos,
        in_view=in_view,
        dop=result,
        grid=grid,
    )
