"""``coopnav sky``: a mission-planning view of the sky from one place at one time.

Orbits come from a RINEX navigation file, an SP3 file, a YUMA/SEM almanac, or the built-in
nominal constellations (the default: GPS).  Prints the satellites above the mask and the
DOPs; ``--ugv-grid`` adds the UWB-augmented PDOP for a UGV anywhere on a ground grid around
the receiver (the quantity of the paper's Fig. 2 and 6).  With no place or time it shows the
built-in default: the paper's ``building`` mask at West Virginia University at a fixed time.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

from coopnav_mav.cliutil import UserError
from coopnav_mav.core.enums import MASK_PRESETS

if TYPE_CHECKING:  # the parser is built without numpy (coopnav --help): imports are lazy
    import numpy as np

    from coopnav_mav.core import masks
    from coopnav_mav.core.skyview import SkyView

DEFAULT_LLA = (39.6295, -79.9559, 300.0)  # WVU, Morgantown (the paper's home)
DEFAULT_TIME = "2026-06-01T12:00:00"
SYSTEM_NAMES = {"gps": "G", "galileo": "E", "glonass": "R", "beidou": "C"}


def register(sub) -> None:
    p = sub.add_parser(
        "sky",
        help="satellites, DOPs and the best UGV placement at a place and time",
        description="The sky at a place and time: the satellites above the mask, their DOPs, "
        "and where a UGV's UWB range would cut the PDOP most.",
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--nav", metavar="FILE", help="RINEX 2/3 navigation file")
    src.add_argument("--sp3", metavar="FILE", help="SP3 precise orbit file")
    src.add_argument("--almanac", metavar="FILE", help="YUMA or SEM almanac (GPS)")
    src.add_argument(
        "--constellation",
        default="gps",
        metavar="LIST",
        help="nominal constellations, comma-separated from gps,galileo,glonass,beidou (default gps)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--lla", nargs=3, type=float, metavar=("LAT_DEG", "LON_DEG", "H_M"),
                       help="the receiver's place, degrees and ellipsoidal metres (default "
                       f"{' '.join(f'{v:g}' for v in DEFAULT_LLA)}: West Virginia University, "
                       "Morgantown)")  # fmt: skip
    where.add_argument("--ecef", nargs=3, type=float, metavar=("X", "Y", "Z"),
                       help="the receiver's place in ECEF metres, instead of --lla")  # fmt: skip
    p.add_argument("--time", metavar="ISO8601", help=f"default {DEFAULT_TIME}")
    p.add_argument("--time-scale", choices=("utc", "gps"), default="utc",
                   help="the scale --time is written in (default utc)")  # fmt: skip
    m = p.add_mutually_exclusive_group()
    m.add_argument("--mask", choices=MASK_PRESETS, help="sky mask preset (default building)")
    m.add_argument("--mask-el", type=float, metavar="DEG",
                   help="a plain elevation mask instead of a preset")  # fmt: skip
    p.add_argument(
        "--wall-az", type=float, default=0.0, metavar="DEG",
        help="azimuth of the building's wall or of the street (default 0: north)",
    )  # fmt: skip
    p.add_argument("--sats", metavar="IDS", help="keep only these satellites, e.g. G02,G05")
    p.add_argument("--ugv-grid", nargs=2, type=float, metavar=("SIZE_M", "STEP_M"),
                   help="also the UWB-augmented PDOP for a UGV at every point of a square "
                   "ground grid this wide and this fine (default: none)")  # fmt: skip
    p.add_argument(
        "--uav-height", type=float, default=30.0, metavar="M",
        help="the receiver's height above the UGV's grid (default 30)",
    )  # fmt: skip
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="sky plot (and grid heat map)")
    p.set_defaults(func=run)


def _source(args, t_gps_s: float):
    from coopnav_mav.core.orbits import NominalConstellation

    try:
        if args.nav or args.sp3 or args.almanac:
            from coopnav_mav import gnss_files
        if args.nav:
            return gnss_files.load_nav(args.nav), args.nav
        if args.sp3:
            return gnss_files.load_sp3(args.sp3), args.sp3
        if args.almanac:
            # an almanac's week is 10-bit: resolve the rollover against the requested time
            return gnss_files.load_almanac(args.almanac, week_hint=t_gps_s), args.almanac
    except ValueError as exc:
        raise UserError(str(exc)) from None
    names = [s.strip().lower() for s in args.constellation.split(",") if s.strip()]
    bad = [n for n in names if n not in SYSTEM_NAMES]
    if bad or not names:
        raise UserError(
            f"unknown constellation {','.join(bad) or '(empty)'}: use {','.join(SYSTEM_NAMES)}"
        )
    systems = tuple(dict.fromkeys(SYSTEM_NAMES[n] for n in names))
    return NominalConstellation(systems), "nominal " + "+".join(names)


def _mask(args) -> masks.Mask:
    from coopnav_mav.core import masks

    if args.mask_el is not None:
        if not -5.0 <= args.mask_el < 90.0:
            raise UserError(f"--mask-el {args.mask_el} is outside [-5, 90) degrees")
        return masks.elevation_mask(math.radians(args.mask_el), name=f"el>{args.mask_el:g}")
    name = args.mask or "building"
    wall = math.radians(args.wall_az)
    if name == "building":
        return masks.building_mask(wall_az_rad=wall)
    if name == "urban-canyon":
        return masks.canyon_mask(street_heading_rad=wall, rx_height_m=args.uav_height)
    return masks.preset(name)


def _receiver(args) -> np.ndarray:
    import numpy as np

    from coopnav_mav.core import frames

    if args.ecef is not None:
        pos = np.array(args.ecef, dtype=float)
        if not np.all(np.isfinite(pos)) or not 6.0e6 < np.linalg.norm(pos) < 7.0e6:
            raise UserError("--ecef is not a position near the Earth's surface (|r| 6000-7000 km)")
        return pos
    lat, lon, h = args.lla if args.lla is not None else DEFAULT_LLA
    if not (-90 <= lat <= 90 and -180 <= lon <= 360 and -1000 < h < 1e6) or not all(
        math.isfinite(v) for v in (lat, lon, h)
    ):
        raise UserError(f"--lla {lat} {lon} {h} is not a valid latitude/longitude/height")
    return frames.lla2ecef(math.radians(lat), math.radians(lon), h)


def build_view(args) -> tuple[SkyView, masks.Mask, str]:
    import numpy as np

    from coopnav_mav.core import gnss_time
    from coopnav_mav.core.skyview import compute_sky

    try:
        t = gnss_time.gps_s_from_iso(args.time or DEFAULT_TIME, args.time_scale)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    source, label = _source(args, t)
    t0, t1 = source.coverage()
    if not t0 <= t <= t1:
        a = gnss_time.datetime_from_gps_s(t0, args.time_scale).isoformat(timespec="seconds")
        b = gnss_time.datetime_from_gps_s(t1, args.time_scale).isoformat(timespec="seconds")
        raise UserError(f"time {args.time} is outside {label} (it covers {a} to {b})")
    rx = _receiver(args)
    mask = _mask(args)
    keep = None
    if args.sats:
        keep = {s.strip().upper() for s in args.sats.split(",") if s.strip()}
        unknown = sorted(keep - set(source.sat_ids))
        if unknown:
            raise UserError(f"--sats names satellites not in {label}: {','.join(unknown)}")
    grid = None
    if args.ugv_grid is not None:
        size, step = args.ugv_grid
        if not (0 < step <= size <= 2000) or size / step > 400:
            raise UserError("--ugv-grid needs 0 < STEP <= SIZE <= 2000 m and at most 400 steps")
        grid = (size, step)
    if args.uav_height <= 0:
        raise UserError("--uav-height must be positive")
    states = source.states(t)
    pos = np.where(states.valid[:, None], states.pos_ecef_m, np.nan)
    view = compute_sky(states.sat_ids, pos, rx, t, mask, keep, grid, args.uav_height)
    if not view.in_view.any():
        raise UserError(
            f"no satellite in view at {args.time or DEFAULT_TIME} under mask {mask.name}"
        )
    return view, mask, label


def to_json(view: SkyView) -> dict:
    import numpy as np

    from coopnav_mav.core import gnss_time

    sel = np.flatnonzero(view.in_view)
    out: dict = {
        "time": gnss_time.datetime_from_gps_s(view.t_gps_s, "utc").isoformat(),
        "t_gps_s": view.t_gps_s,
        "sats": [
            {
                "id": view.sat_ids[i],
                "az_deg": float(np.degrees(view.az_rad[i])),
                "el_deg": float(np.degrees(view.el_rad[i])),
                "ecef_m": [float(v) for v in view.sat_pos_ecef_m[i]],
            }
            for i in sel
        ],
        "blocked": [view.sat_ids[i] for i in np.flatnonzero(~view.in_view)],
        "dop": {k: (v if math.isfinite(v) else None) for k, v in view.dop.as_dict().items()},
    }
    if not view.dop.ok:
        out["dop_reason"] = view.dop.reason
    if view.grid is not None:
        g = view.grid
        out["ugv"] = {
            "best_pdop": float(g.pdop[g.best_index]),
            "best_enu_m": [float(v) for v in g.pos_enu_m[g.best_index]],
            "worst_pdop": float(g.pdop[g.worst_index]),
            "worst_enu_m": [float(v) for v in g.pos_enu_m[g.worst_index]],
        }
    return out


def render(view: SkyView, mask_name: str, label: str):
    """A rich renderable: the satellite table and the DOP summary."""
    import numpy as np
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    from coopnav_mav.core import frames, gnss_time

    when = gnss_time.datetime_from_gps_s(view.t_gps_s, "utc").isoformat(timespec="seconds")
    lat, lon, h = frames.ecef2lla(view.rx_pos_ecef_m)
    heading = Text(
        f"Sky at {float(np.degrees(lat)):.5f}, {float(np.degrees(lon)):.5f}, {float(h):.1f} m"
        f" | {when} UTC | {label} | mask {mask_name}",
        style="bold",
    )
    table = Table()
    table.add_column("sat")
    table.add_column("az (deg)", justify="right")
    table.add_column("el (deg)", justify="right")
    table.add_column("status")
    order = np.argsort(-view.el_rad)
    for i in order:
        used = bool(view.in_view[i])
        table.add_row(
            view.sat_ids[i],
            f"{np.degrees(view.az_rad[i]):6.1f}",
            f"{np.degrees(view.el_rad[i]):5.1f}",
            "in view" if used else "[dim]blocked[/dim]",
        )
    d = view.dop
    if d.ok:
        summary = (
            f"{int(view.in_view.sum())} in view  GDOP {d.gdop:.2f}  PDOP {d.pdop:.2f}  "
            f"HDOP {d.hdop:.2f}  VDOP {d.vdop:.2f}  TDOP {d.tdop:.2f}"
        )
    else:
        summary = f"{int(view.in_view.sum())} in view  DOP: inf ({d.reason})"
    parts = [heading, table, Text(summary)]
    if view.grid is not None:
        g = view.grid
        b = g.pos_enu_m[g.best_index]
        parts.append(
            Text(
                f"UGV grid {g.size_m:g} m / {g.step_m:g} m: best PDOP {g.pdop[g.best_index]:.2f} "
                f"at E {b[0]:+.1f} N {b[1]:+.1f} m, worst {g.pdop[g.worst_index]:.2f}"
            )
        )
    return Group(*parts)


def run(args) -> int:
    from rich.console import Console

    view, mask, label = build_view(args)
    Console().print(render(view, mask.name, label))
    if args.json:
        try:
            with open(args.json, "w", encoding="utf-8") as fh:
                json.dump(to_json(view), fh, indent=2)
                fh.write("\n")
        except OSError as exc:
            raise UserError(f"cannot write {args.json}: {exc.strerror}") from None
    if args.plot:
        from coopnav_mav.ui.skyplot import plot_sky

        try:
            plot_sky(view, mask, args.plot, title=label)
        except OSError as exc:
            raise UserError(f"cannot write {args.plot}: {exc.strerror}") from None
    return 0
