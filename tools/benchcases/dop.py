"""DOP benchmark cases: the batched Sherman-Morrison PDOP grid and its naive baseline."""

from __future__ import annotations

import numpy as np

from coopnav_mav.core import dop, frames, masks
from coopnav_mav.core.orbits import NominalConstellation


def _building_geometry() -> np.ndarray:
    """G of a UAV against a building at a fixed place/time (deterministic)."""
    rx = frames.lla2ecef(np.radians(39.63), np.radians(-79.95), 300.0)
    sats = NominalConstellation(("G",)).states(2200 * 604800.0 + 300000.0)
    az, el, _ = frames.azel(sats.pos_ecef_m, rx)
    vis = masks.preset("building").visible(az, el)
    return dop.geometry_matrix(frames.enu_from_azel(az[vis], el[vis]))


def _grid_case(size_m: float, step_m: float):
    def setup():
        G = _building_geometry()
        grid = dop.ground_grid(size_m, step_m, up_m=-30.0)
        uav = np.zeros(3)
        return lambda: dop.augmented_pdop_grid(G, uav, grid)

    return setup


def naive_augmented_pdop(G: np.ndarray, pos_uav_enu_m, grid: np.ndarray) -> np.ndarray:
    """Baseline: one ``np.linalg.inv`` per candidate (what the batched form replaces)."""
    out = np.empty(len(grid))
    rows = dop.uwb_rows(dop.uwb_unit_vectors(pos_uav_enu_m, grid), G.shape[1])
    for i, row in enumerate(rows):
        Ga = np.vstack((G, row))
        out[i] = np.sqrt(np.trace(np.linalg.inv(Ga.T @ Ga)[:3, :3]))
    return out


def _naive_setup():
    G = _building_geometry()
    grid = dop.ground_grid(50.0, 1.0, up_m=-30.0)
    return lambda: naive_augmented_pdop(G, np.zeros(3), grid)


CASES = {
    "pdop_grid_2601": _grid_case(50.0, 1.0),
    "pdop_grid_40401": _grid_case(200.0, 1.0),
    "pdop_grid_2601_naive": _naive_setup,
}
REPEATS = {"pdop_grid_2601_naive": 5}
