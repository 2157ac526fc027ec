"""The run as RTKLIB ``.pos`` files, GeoJSON and CSV (module docstring of
:mod:`coopnav_mav.export`).  GeoJSON (RFC 7946) and CSV are written with the standard
library's ``json`` and ``csv``."""

from __future__ import annotations

import csv
import json
import math

import numpy as np

from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.runrecord import RunRecord
from coopnav_mav.export.pos import Q_FIX, Q_SINGLE, PosWriter
from coopnav_mav.export.tracks import Track

PROGRAM = "coopnav"
POS_FILES = {  # (vehicle, what) -> file, receiver line, RTKLIB quality flag
    ("uav", "estimate"): ("uav.pos", "uav (the companion's solution)", Q_SINGLE),
    ("ugv", "reported"): ("ugv.pos", "ugv (its own reported position)", Q_SINGLE),
    ("uav", "truth"): ("truth_uav.pos", "uav (simulation truth, not a solution)", Q_FIX),
    ("ugv", "truth"): ("truth_ugv.pos", "ugv (simulation truth, not a solution)", Q_FIX),
}
CSV_COLUMNS = (
    "t_gps_s", "epoch_seq", "lat_deg", "lon_deg", "h_m", "e_m", "n_m", "u_m",
    "sigma_e_m", "sigma_n_m", "sigma_u_m", "err_e_m", "err_n_m", "err_u_m",
    "pdop_gnss", "pdop_aug", "sats_used", "sats_gated", "uwb_range_m", "uwb_residual_m",
    "uwb_test_ratio", "ugv_e_m", "ugv_n_m", "ugv_u_m", "target_e_m", "target_n_m",
    "keepout_radius_m", "health",
)  # fmt: skip


def write_pos_files(rec: RunRecord, tracks: list[Track], out_dir: str):
    """One ``.pos`` file per track (:data:`POS_FILES`); ``(paths, skipped)``."""
    import os

    by = {(t.name, t.what): t for t in tracks}
    written, skipped = [], {}
    for key, (name, receiver, q) in POS_FILES.items():
        tr = by.get(key)
        if tr is None:
            skipped[name] = "no such positions in this run" + (
                " (truth comes only from the simulator)" if key[1] == "truth" else "")  # fmt: skip
            continue
        sats = rec.num_sats_used[tr.ok] if key[0] == "uav" else np.zeros(tr.n, dtype=int)
        path = os.path.join(out_dir, name)
        lat0, lon0, h0 = rec.origin_lla
        origin = (f"origin of the ENU frame: lat {math.degrees(lat0):.7f} lon "
                  f"{math.degrees(lon0):.7f} deg, h {h0:.3f} m")  # fmt: skip
        with open(path, "w", encoding="ascii") as fh:
            w = PosWriter(fh, PROGRAM, receiver, (f"strategy {rec.strategy or 'none'}", origin))
            for i in range(tr.n):
                cov = tr.cov_ecef_m2[i] if tr.cov_ecef_m2 is not None else None
                w.write(tr.t_gps_s[i], tr.pos_ecef_m[i], int(sats[i]), q=q, cov_ecef_m2=cov)
        written.append(path)
    return written, skipped


def _coords(tr: Track) -> list[list[float]]:
    return [[round(float(a), 8), round(float(b), 8), round(float(c), 3)]
            for a, b, c in zip(tr.lon_deg, tr.lat_deg, tr.h_m, strict=True)]  # fmt: skip


def write_geojson(rec: RunRecord, tracks: list[Track], path: str) -> str:
    """A FeatureCollection: per track a LineString (lon, lat, ellipsoidal height) and a
    Point at its last position, with ``vehicle``, ``what``, ``t_first_gps_s``,
    ``t_last_gps_s`` properties."""
    feats = []
    for tr in tracks:
        props = {"vehicle": tr.name, "what": tr.what, "t_first_gps_s": float(tr.t_gps_s[0]),
                 "t_last_gps_s": float(tr.t_gps_s[-1]), "epochs": tr.n}  # fmt: skip
        coords = _coords(tr)
        geom = ({"type": "LineString", "coordinates": coords} if len(coords) > 1
                else {"type": "Point", "coordinates": coords[0]})  # fmt: skip
        feats.append({"type": "Feature", "geometry": geom, "properties": props})
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": coords[-1]},
                      "properties": {**props, "at": "last"}})  # fmt: skip
    doc = {"type": "FeatureCollection", "features": feats,
           "properties": {"strategy": rec.strategy or "none", "epochs": rec.n_epochs}}  # fmt: skip
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, allow_nan=False)
        fh.write("\n")
    return path


def _cell(x) -> str:
    if isinstance(x, str):
        return x
    if isinstance(x, int | np.integer):
        return str(int(x))
    x = float(x)
    return "" if math.isnan(x) else ("inf" if math.isinf(x) else repr(x))  # every digit


def write_csv(rec: RunRecord, path: str) -> str:
    """One row per epoch (:data:`CSV_COLUMNS`; ENU about the record's frame, metres; an
    empty cell: unknown, ``inf``: a PDOP without a fix; ``health`` the flags' names)."""
    from coopnav_mav.core.frames import ecef2lla

    lat, lon, h = (np.atleast_1d(np.asarray(v, float)) for v in ecef2lla(rec.pos_ecef_m))
    err, sig = rec.error_enu_m, rec.sigma_enu_m
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for k in range(rec.n_epochs):
            flags = "|".join(f.name.lower() for f in NavHealth if f.name and rec.health[k] & f)
            row = (rec.t_gps_s[k], int(rec.epoch_seq[k]), math.degrees(lat[k]),
                   math.degrees(lon[k]), h[k], *rec.pos_enu_m[k], *sig[k], *err[k],
                   rec.pdop_gnss[k], rec.pdop_aug[k], int(rec.num_sats_used[k]),
                   int(rec.num_sats_gated[k]), rec.uwb_range_m[k], rec.uwb_residual_m[k],
                   rec.uwb_test_ratio[k], *rec.ugv_pos_enu_m[k],
                   *rec.planner_target_enu_m[k, :2], rec.keepout_radius_m[k], flags)  # fmt: skip
            w.writerow([_cell(x) for x in row])
    return path
