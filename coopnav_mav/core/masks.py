"""Sky masks: which satellites a receiver can see, as a per-azimuth elevation profile.

A mask is the lowest visible elevation ``el_min(az)`` sampled on ``N_AZ`` azimuth bins
(0.1 deg); a satellite at (az, el) is visible when ``el > el_min(az)``.  Masks compose by
taking the pointwise maximum (a satellite must clear every obstruction).

Wall model (urban canyon): a street of heading ``psi`` (azimuth of its axis) between two
infinite vertical walls parallel to it.  From a receiver at height ``h`` whose horizontal
distance to the right/left wall is ``d_r``/``d_l``, the wall top seen toward azimuth ``az``
lies at horizontal distance ``d / |sin(az - psi)|`` on the side ``sign(sin(az - psi))``
(positive: right of the street axis), so

    el_wall(az) = atan2(H_side - h, d_side / |sin(az - psi)|)   (0 along the street axis).

Presets follow the paper: ``building`` blocks everything below 50 deg within a 180 deg
sector centred on the wall's azimuth (the UAV is up against a tall building) and leaves
the other half of the sky open above the normal elevation mask; ``urban-canyon`` has walls
on both sides of a street; ``open-sky`` is the elevation mask alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.enums import MASK_PRESETS

N_AZ = 3600
AZ_BIN_RAD = 2 * np.pi / N_AZ
_AZ_CENTERS = (np.arange(N_AZ) + 0.5) * AZ_BIN_RAD

DEFAULT_EL_MASK_RAD = np.radians(10.0)
PRESETS = MASK_PRESETS


@dataclass(frozen=True, slots=True, eq=False)
class Mask:
    """Per-azimuth minimum elevation (radians) on ``N_AZ`` bins; ``name`` for display."""

    el_min_rad: np.ndarray
    name: str = "custom"

    def min_elevation(self, az_rad) -> np.ndarray:
        """Lowest visible elevation toward each azimuth (radians)."""
        idx = (np.mod(np.asarray(az_rad, dtype=float), 2 * np.pi) / AZ_BIN_RAD).astype(int)
        return self.el_min_rad[np.minimum(idx, N_AZ - 1)]

    def visible(self, az_rad, el_rad) -> np.ndarray:
        """Boolean array: above the profile at its azimuth."""
        return np.asarray(el_rad, dtype=float) > self.min_elevation(az_rad)

    def combine(self, other: Mask, name: str | None = None) -> Mask:
        return Mask(
            np.maximum(self.el_min_rad, other.el_min_rad), name or f"{self.name}+{other.name}"
        )

    def profile_deg(self, step_deg: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """(az_deg, el_min_deg) sampled every ``step_deg`` (for plots and JSON)."""
        az = np.arange(0.0, 360.0, step_deg)
        return az, np.degrees(self.min_elevation(np.radians(az)))


def elevation_mask(el_min_rad: float = DEFAULT_EL_MASK_RAD, name: str = "open-sky") -> Mask:
    return Mask(np.full(N_AZ, float(el_min_rad)), name)


def _in_sector(az_from_rad: float, az_to_rad: float) -> np.ndarray:
    """Bins whose centre lies in the clockwise sector [from, to) (wrapping through north)."""
    width = np.mod(az_to_rad - az_from_rad, 2 * np.pi)
    if width == 0 and az_to_rad != az_from_rad:
        width = 2 * np.pi
    return np.mod(_AZ_CENTERS - az_from_rad, 2 * np.pi) < width


def sector_mask(
    sectors: list[tuple[float, float, float]],
    el_min_rad: float = DEFAULT_EL_MASK_RAD,
    name: str = "sectors",
) -> Mask:
    """Azimuth sectors ``(az_from_rad, az_to_rad, el_block_rad)`` (clockwise) over an
    elevation mask: inside a sector everything below ``el_block_rad`` is blocked."""
    prof = np.full(N_AZ, float(el_min_rad))
    for az0, az1, el_block in sectors:
        sel = _in_sector(az0, az1)
        prof[sel] = np.maximum(prof[sel], el_block)
    return Mask(prof, name)


def building_mask(
    wall_az_rad: float = 0.0,
    width_rad: float = np.pi,
    block_el_rad: float = np.radians(50.0),
    el_min_rad: float = DEFAULT_EL_MASK_RAD,
) -> Mask:
    """The paper's Fig. 2 case: a ``width_rad`` sector centred on the wall's azimuth blocked
    below ``block_el_rad``; the rest of the sky open above ``el_min_rad``."""
    half = width_rad / 2.0
    return sector_mask(
        [(wall_az_rad - half, wall_az_rad + half, block_el_rad)], el_min_rad, "building"
    )


def canyon_mask(
    street_heading_rad: float = 0.0,
    dist_right_m: float = 20.0,
    dist_left_m: float = 20.0,
    height_right_m: float = 45.0,
    height_left_m: float = 45.0,
    rx_height_m: float = 30.0,
    el_min_rad: float = DEFAULT_EL_MASK_RAD,
) -> Mask:
    """Walls on both sides of a street (see the module docstring for the geometry)."""
    s = np.sin(_AZ_CENTERS - street_heading_rad)
    right = s > 0
    d = np.where(right, dist_right_m, dist_left_m)
    dh = np.where(right, height_right_m, height_left_m) - rx_height_m
    with np.errstate(divide="ignore"):
        horiz = d / np.abs(s)
    el_wall = np.arctan2(dh, horiz)
    return Mask(np.maximum(el_wall, el_min_rad), "urban-canyon")


def preset(name: str, **kwargs) -> Mask:
    """A named preset; keyword arguments go to its constructor.

    ``open-sky``: :func:`elevation_mask`; ``building``: :func:`building_mask`;
    ``urban-canyon``: :func:`canyon_mask`."""
    if name == "open-sky":
        return elevation_mask(**kwargs)
    if name == "building":
        return building_mask(**kwargs)
    if name == "urban-canyon":
        return canyon_mask(**kwargs)
    raise ValueError(f"unknown mask preset {name!r} (choose from {', '.join(PRESETS)})")
