"""``coopnav solve ROVER --base BASE``: a rover's position relative to a base station (RTK).

The two RINEX observation files go through :func:`coopnav_mav.core.rtk.pair.solve_pair`:
double-differenced code and carrier phase on every frequency both receivers observe (GPS
L1 and L2), float single-difference ambiguities, integers by LAMBDA with RTKLIB's ratio test
(3.0) and a bootstrapped success rate of at least 0.99, partial fixing and fix-and-hold
(:mod:`coopnav_mav.core.rtk`).  Kinematic by default (the rover's position free at every
epoch, as RTKLIB's kinematic mode without a motion model); ``--static`` holds it constant.

The base's position is its file's ``APPROX POSITION XYZ`` unless ``--base-pos`` gives it:
an error in it moves the whole solution by about as much, and the baseline by a part in
``|error| / range`` (a metre: 0.2 mm over 3 km).  Orbits: ``--nav`` (and ``--nav-base``,
merged with it: both receivers must use the same ephemeris records), or ``--sp3``.

Output: a summary, and with ``--json`` the keys ``epochs``, ``fixed_epochs``, ``fix_rate``,
``mean_ecef_m`` (the rover over the fixed epochs; null without one), ``baseline_ecef_m``
(the same minus the base), ``base_ecef_m``, ``mode``, ``counters`` and ``per_epoch``
(``t_gps_s``, ``ecef_m``, ``fix``: "fixed", "float" or "single"; ``ratio``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from coopnav_mav.cliutil import UserError, check_writable, write_json

if TYPE_CHECKING:  # the parser is built without numpy (coopnav --help): imports are lazy
    import numpy as np

NOT_WITH_BASE = {
    "mode": "--mode",
    "kinematic": "--kinematic",
    "tgd_nav": "--tgd-nav",
    "ref": "--ref",
    "plot": "--plot",
}
"""Flags of the single-receiver solver that have no meaning against a base."""
BASE_ONLY = {"nav_base": "--nav-base", "base_pos": "--base-pos", "static": "--static"}


def add_arguments(p) -> None:
    """The relative solver's flags on ``coopnav solve``'s parser."""
    g = p.add_argument_group("relative positioning (RTK) against a base station")
    g.add_argument(
        "--base",
        metavar="BASE",
        help="the base's RINEX observation file: solve ROVER relative to it",
    )
    g.add_argument(
        "--nav-base", metavar="FILE", help="the base's navigation file (merged with --nav)"
    )
    g.add_argument(
        "--base-pos",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="the base's ECEF position (m; default: its file's APPROX POSITION XYZ)",
    )
    g.add_argument("--static", action="store_true", help="a static rover (default kinematic)")  # fmt: skip


def check_args(args) -> None:
    """Every flag checked before a file is read (one-line errors)."""
    import numpy as np

    if args.base is None:
        given = [flag for name, flag in BASE_ONLY.items() if getattr(args, name, None)]
        if given:
            raise UserError(f"{given[0]} goes with --base")
        return
    for name, flag in NOT_WITH_BASE.items():
        v = getattr(args, name, None)
        if v and not (name == "mode" and v == "auto"):
            raise UserError(f"{flag} does not apply with --base")
    if not -5.0 <= args.el_mask < 90.0:
        raise UserError(f"--el-mask {args.el_mask} is outside [-5, 90) degrees")
    if args.nav_base and not args.nav:
        raise UserError("--nav-base goes with --nav")
    if args.base_pos is not None:
        _check_position(np.array(args.base_pos, dtype=float), "--base-pos")
    for path in (args.obs, args.base, args.nav or args.sp3, args.nav_base):
        if path is not None and not Path(path).is_file():
            raise UserError(f"no such file: {path}")
    if Path(args.obs).resolve() == Path(args.base).resolve():
        raise UserError("--base is the rover's own file")
    check_writable(args.json)


def _check_position(pos: np.ndarray, what: str) -> None:
    import numpy as np

    if not np.all(np.isfinite(pos)) or not 6.0e6 < np.linalg.norm(pos) < 7.0e6:
        raise UserError(f"{what} is not a position near the Earth's surface")


def _load(args):
    import numpy as np

    from coopnav_mav import gnss_files
    from coopnav_mav.core.orbits import merge_ephemerides

    try:
        rover = gnss_files.load_obs(args.obs)
        base = gnss_files.load_obs(args.base)
        if args.nav:
            orbits = gnss_files.load_nav(args.nav)
            if args.nav_base:
                orbits = merge_ephemerides(orbits, gnss_files.load_nav(args.nav_base))
        else:
            orbits = gnss_files.load_sp3(args.sp3)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    for path, obs in ((args.obs, rover), (args.base, base)):
        if not obs.epochs:
            raise UserError(f"{path}: no observation epochs")
    if args.base_pos is not None:
        base_pos = np.array(args.base_pos, dtype=float)
    elif base.header.approx_pos_ecef_m is not None:
        base_pos = np.array(base.header.approx_pos_ecef_m, dtype=float)
        _check_position(base_pos, f"{args.base}: APPROX POSITION XYZ")
    else:
        raise UserError(f"{args.base}: no APPROX POSITION XYZ in its header; give --base-pos")
    return rover, base, orbits, base_pos


def solve(args) -> dict:
    """The relative solution of the files (module docstring)."""
    import numpy as np

    from coopnav_mav.core.rtk.baseline import FIXED, RtkConfig
    from coopnav_mav.core.rtk.pair import pair_filter

    check_args(args)
    rover, base, orbits, base_pos = _load(args)
    cfg = RtkConfig(static=args.static, el_mask_rad=math.radians(args.el_mask))
    filt, epochs = pair_filter(rover, base, orbits, base_pos, cfg)
    sols = [filt.step(a, b) for a, b in epochs]
    if not sols:
        raise UserError(f"{args.obs} and {args.base} have no epoch in common")
    fixed = [s for s in sols if s.status == FIXED]
    mean = np.mean([s.rover_pos_ecef_m for s in fixed], axis=0) if fixed else None
    return {
        "rover_file": str(args.obs),
        "base_file": str(args.base),
        "mode": "static" if args.static else "kinematic",
        "epochs": len(sols),
        "fixed_epochs": len(fixed),
        "fix_rate": len(fixed) / len(sols),
        "mean_ecef_m": None if mean is None else [float(v) for v in mean],
        "baseline_ecef_m": None if mean is None else [float(v) for v in mean - base_pos],
        "base_ecef_m": [float(v) for v in base_pos],
        "counters": {k: int(v) for k, v in sorted(filt.counters.items())},
        "per_epoch": [
            {
                "t_gps_s": float(s.t_gps_s),
                "ecef_m": [float(v) for v in s.rover_pos_ecef_m],
                "fix": s.status,
                "ratio": float(s.ratio),
            }
            for s in sols
        ],
    }


def run(args) -> int:
    import numpy as np

    from coopnav_mav.core import frames

    res = solve(args)
    n, k = res["epochs"], res["fixed_epochs"]
    print(
        f"{res['rover_file']} against {res['base_file']} ({res['mode']}): "
        f"{k} of {n} epochs fixed ({100.0 * res['fix_rate']:.1f} %)"
    )
    if res["mean_ecef_m"] is not None:
        mean = np.array(res["mean_ecef_m"])
        lat, lon, h = (float(v) for v in frames.ecef2lla(mean))
        base = np.array(res["base_ecef_m"])
        enu = frames.LocalFrame(*frames.ecef2lla(base)).vec_ecef2enu(mean - base)
        print(f"  rover (mean of fixed)  {math.degrees(lat):.9f} deg  "
              f"{math.degrees(lon):.9f} deg  {h:.4f} m")  # fmt: skip
        print("  baseline E/N/U  " + "  ".join(f"{v:.4f}" for v in enu)
              + f" m  (length {np.linalg.norm(enu):.4f} m)")  # fmt: skip
    if args.json:
        write_json(args.json, res)
    return 0
