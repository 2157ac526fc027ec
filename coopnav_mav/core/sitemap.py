"""A map of the site: building footprints (WGS-84 longitude/latitude, degrees) with their
heights above the ground.

What it gives, in any local ENU frame (:class:`~coopnav_mav.core.frames.LocalFrame`):

* :meth:`SiteMap.footprints_enu` -- the polygons the UGV cannot drive into (the planner's
  obstacles, :mod:`coopnav_mav.core.planner.obstacles`);
* :meth:`SiteMap.sky_mask` -- the sky a receiver sees from a place among them
  (:func:`coopnav_mav.core.masks.from_buildings`: every wall's top, per azimuth), for the
  buildings whose height is known.

Footprints are simple polygons (outer rings; a courtyard is not modelled), counter-clockwise
seen from above.  Reading a GeoJSON file is the loader's (``coopnav_mav.mapfile``); the core
takes coordinates, never files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core import masks
from coopnav_mav.core.frames import LocalFrame, ecef2lla, lla2ecef


@dataclass(frozen=True, slots=True, eq=False)
class MapBuilding:
    """One footprint ``lonlat_deg`` ``(N, 2)`` (longitude, latitude; N >= 3, not closed) and
    its height above the ground (m; NaN: unknown -- an obstacle, no sky mask)."""

    lonlat_deg: np.ndarray
    height_m: float = math.nan
    name: str = ""

    def __post_init__(self) -> None:
        a = np.array(self.lonlat_deg, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 3 or not np.all(np.isfinite(a)):
            raise ValueError("map: a footprint needs 3 or more finite (lon, lat) vertices")
        if np.any(np.abs(a[:, 1]) > 90.0) or np.any(np.abs(a[:, 0]) > 180.0):
            raise ValueError("map: footprint coordinates outside longitude/latitude range")
        if not (math.isnan(self.height_m) or self.height_m > 0):
            raise ValueError(f"map: a building's height must be > 0 (got {self.height_m})")
        a.setflags(write=False)
        object.__setattr__(self, "lonlat_deg", a)


@dataclass(frozen=True, slots=True, eq=False)
class SiteMap:
    """The site's buildings (module docstring)."""

    buildings: tuple[MapBuilding, ...] = ()

    @classmethod
    def from_enu(cls, frame: LocalFrame, footprints_enu_m, heights_m) -> SiteMap:
        """A map of footprints given in ``frame``'s ENU (m, at its ground height)."""
        out = []
        for poly, h in zip(footprints_enu_m, heights_m, strict=True):
            P = np.asarray(poly, dtype=float)
            enu = np.column_stack((P[:, 0], P[:, 1], np.zeros(len(P))))
            lat, lon, _ = ecef2lla(frame.enu2ecef(enu))
            out.append(MapBuilding(np.degrees(np.column_stack((lon, lat))), float(h)))
        return cls(tuple(out))

    def centroid_lonlat_deg(self) -> tuple[float, float]:
        """The mean of every vertex (where a scenario on this map puts its origin)."""
        v = np.vstack([b.lonlat_deg for b in self.buildings])
        return float(v[:, 0].mean()), float(v[:, 1].mean())

    def footprints_enu(self, frame: LocalFrame) -> tuple[np.ndarray, ...]:
        """Every footprint ``(N, 2)`` in ``frame``'s ENU (east, north; m), counter-clockwise."""
        out = []
        for b in self.buildings:
            lon, lat = np.radians(b.lonlat_deg[:, 0]), np.radians(b.lonlat_deg[:, 1])
            ecef = lla2ecef(lat, lon, np.full(len(lat), frame.h0_m))
            en = frame.ecef2enu(ecef)[:, :2]
            if _area2(en) < 0:
                en = en[::-1]
            en.setflags(write=False)
            out.append(en)
        return tuple(out)

    def heights_m(self) -> np.ndarray:
        return np.array([b.height_m for b in self.buildings], dtype=float)

    def sky_mask(self, frame: LocalFrame, rx_enu_m, el_min_rad: float = masks.DEFAULT_EL_MASK_RAD):
        """The sky seen from ``rx_enu_m`` (ENU in ``frame``; its up above the frame's ground)
        over the elevation mask: :func:`coopnav_mav.core.masks.from_buildings`."""
        h = self.heights_m()
        known = np.isfinite(h)
        polys = [p for p, k in zip(self.footprints_enu(frame), known, strict=True) if k]
        return masks.from_buildings(polys, h[known], rx_enu_m, el_min_rad)


def _area2(P: np.ndarray) -> float:
    """Twice the signed area (positive counter-clockwise)."""
    return float(np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1]))
