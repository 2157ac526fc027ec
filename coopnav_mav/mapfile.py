"""Reading a map of building footprints: ``--map FILE.geojson`` -> :class:`SiteMap`.

GeoJSON (RFC 7946: WGS-84 longitude/latitude in degrees) as OpenStreetMap exports write it:
a FeatureCollection whose Polygon and MultiPolygon features are buildings (other geometry
kinds, a point of interest or a road, are skipped).  A building's height above the ground
is its ``height`` property (metres; a string such as ``"12 m"`` too) or else its
``building:levels`` times :data:`LEVEL_HEIGHT_M`; without either the footprint is still an
obstacle to the UGV but hides no sky.  Each polygon's outer ring is the footprint (holes
are dropped: a UGV does not drive into a courtyard).

Shapely parses and checks the geometry (a self-crossing ring is repaired with
``make_valid``; what cannot be made a polygon is refused), rather than code written here
for every corner of the format.  Any mistake is one line (:class:`MapError`).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from coopnav_mav.cliutil import UserError
from coopnav_mav.core.sitemap import MapBuilding, SiteMap

LEVEL_HEIGHT_M = 3.0
"""The height of one storey, for ``building:levels`` (OpenStreetMap's own rule of thumb)."""


class MapError(UserError, ValueError):
    """A map file that cannot be read (one line)."""


def _height(props: dict) -> float:
    h = props.get("height")
    if h is not None:
        m = re.match(r"^\s*([0-9]+(?:\.[0-9]+)?)\s*(m)?\s*$", str(h))
        if m:
            return float(m.group(1))
    lv = props.get("building:levels")
    if lv is not None:
        try:
            return float(lv) * LEVEL_HEIGHT_M
        except ValueError:
            pass
    return math.nan


def read_geojson(text: str, where: str = "map") -> SiteMap:
    """The buildings of a GeoJSON text (module docstring)."""
    from shapely.geometry import MultiPolygon, Polygon, shape
    from shapely.validation import make_valid

    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MapError(f"{where}: not JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(doc, dict):
        raise MapError(f"{where}: not a GeoJSON object")
    if doc.get("type") == "FeatureCollection":
        feats = doc.get("features")
    elif doc.get("type") == "Feature":
        feats = [doc]
    else:
        raise MapError(f"{where}: expected a GeoJSON FeatureCollection or Feature")
    if not isinstance(feats, list):
        raise MapError(f"{where}: 'features' is not a list")
    out = []
    for i, f in enumerate(feats):
        geom = f.get("geometry") if isinstance(f, dict) else None
        if not isinstance(geom, dict) or geom.get("type") not in ("Polygon", "MultiPolygon"):
            continue
        try:
            g = shape(geom)
        except (ValueError, TypeError, AttributeError, IndexError) as exc:
            raise MapError(f"{where}: feature {i}: bad geometry ({exc})") from None
        if not g.is_valid:
            g = make_valid(g)
        polys = [g] if isinstance(g, Polygon) else list(getattr(g, "geoms", []))
        polys = [p for p in polys if isinstance(p, Polygon) and not p.is_empty]
        if isinstance(g, MultiPolygon | Polygon) and not polys:
            raise MapError(f"{where}: feature {i}: an empty polygon")
        props = f.get("properties") or {}
        h = _height(props)
        name = str(props.get("name", ""))
        for p in polys:
            ring = np.asarray(p.exterior.coords, dtype=float)[:-1, :2]
            try:
                out.append(MapBuilding(ring, h, name))
            except ValueError as exc:
                raise MapError(f"{where}: feature {i}: {exc}") from None
    if not out:
        raise MapError(f"{where}: no building footprints (Polygon features) in it")
    return SiteMap(tuple(out))


def load_map(path: str | Path) -> SiteMap:
    """:func:`read_geojson` of a file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError(f"map file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"cannot read map {path}: {exc}") from None
    return read_geojson(text, str(path))
