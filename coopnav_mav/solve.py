"""``coopnav solve``: a real RINEX observation file through the navigation filter.

The observations go through :mod:`coopnav_mav.core.obs_prep` (ionosphere removed: Klobuchar
on one frequency, the iono-free combination on two) into ordinary ``GnssEpoch`` events, and
through the same navigator, measurement models and gates as a flight, in its GNSS-only
motion model (``NavConfig.motion = "pv"``: position and velocity with white acceleration;
no IMU).  The receiver model is a geodetic station's (:func:`station_gnss`): 0.3 m code,
3 mm phase, 1 m zero-elevation multipath (cos-el) over 5 minutes, the broadcast
orbit/clock error -- and, on one frequency, the Klobuchar model's residual (about half the
delay, metres, slowly varying) carried by the same per-satellite state.

Output: a table, ``--json`` (``epochs``, ``mean_ecef_m``, ``mean_lla``, ``std_enu_m``, the
per-epoch solutions; with ``--ref`` the mean's offset from a reference position) and
``--plot`` (E/N/U about the mean, or the reference, with the filter's 3-sigma).
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace
from typing import TYPE_CHECKING

from coopnav_mav import solve_rtk
from coopnav_mav.cliutil import UserError, check_writable, write_json
from coopnav_mav.core.enums import OBS_MODES

if TYPE_CHECKING:  # the parser is built without numpy (coopnav --help): imports are lazy
    from coopnav_mav.core.nav.config import NavConfig
    from coopnav_mav.core.sensor_specs import GnssNoiseSpec

STATION = dict(
    code_sigma_m=0.3,
    phase_sigma_m=0.003,
    phase_el_model="none",
    mp_sigma_m=1.0,
    mp_tau_s=300.0,
    mp_phase_sigma_m=0.003,
    orbit_error_rac_m=(0.3, 1.2, 0.7),
    sat_clock_error_m=0.5,
)
"""A geodetic station's receiver and its sky (defaults of ``coopnav solve``):
:func:`station_gnss`."""


@functools.cache
def station_gnss() -> GnssNoiseSpec:
    """:data:`STATION` as a ``GnssNoiseSpec``."""
    from coopnav_mav.core.sensor_specs import GnssNoiseSpec

    return GnssNoiseSpec(**STATION)


KLOBUCHAR_RESIDUAL_M = 1.5
"""Klobuchar removes about half of the L1 delay (IS-GPS-200: ~50 % RMS); the residual of a
few metres varies over hours, so it joins the per-satellite orbit/clock state."""


def register(sub) -> None:
    p = sub.add_parser("solve", help="solve a RINEX observation file with the navigation filter")
    p.add_argument("obs", metavar="OBS", help="RINEX 2/3 observation file (.gz too)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--nav", metavar="FILE", help="RINEX 2/3 navigation file")
    src.add_argument("--sp3", metavar="FILE", help="SP3 precise orbit file")
    p.add_argument(
        "--tgd-nav", metavar="FILE", help="with --sp3: a navigation file for TGD and Klobuchar"
    )
    p.add_argument("--mode", choices=OBS_MODES, default="auto", help="observables (default auto)")
    p.add_argument("--kinematic", action="store_true", help="a moving receiver (default static)")
    p.add_argument("--el-mask", type=float, default=10.0, metavar="DEG", help="default 10")
    p.add_argument(
        "--ref", nargs=3, type=float, metavar=("X", "Y", "Z"), help="reference ECEF position (m)"
    )
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="E/N/U against time")
    solve_rtk.add_arguments(p)
    p.set_defaults(func=run)


def _load(args):
    from coopnav_mav import gnss_files

    try:
        obs = gnss_files.load_obs(args.obs)
        nav = gnss_files.load_nav(args.nav) if args.nav else None
        orbits = nav if nav is not None else gnss_files.load_sp3(args.sp3)
        if args.tgd_nav:
            nav = gnss_files.load_nav(args.tgd_nav)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if not obs.epochs:
        raise UserError(f"{args.obs}: no observation epochs")
    return obs, orbits, nav


def nav_config(mode: str, kinematic: bool, el_mask_rad: float) -> NavConfig:
    """The filter's configuration for a real receiver (module docstring).  An SP3 file is
    not assumed better than the broadcast orbits: some are fits to them (NGA's "FIT"
    products), and without the matching clock file the SP3 clocks are the broadcast ones."""
    from coopnav_mav.core.nav.config import NavConfig

    g = station_gnss()
    if mode == "L1":
        g = replace(g, sat_clock_error_m=math.hypot(g.sat_clock_error_m, KLOBUCHAR_RESIDUAL_M))
    else:  # iono-free: three times the noise of one code and one phase
        g = replace(g, phase_sigma_m=3.0 * g.phase_sigma_m, mp_sigma_m=3.0 * g.mp_sigma_m,
                    mp_phase_sigma_m=3.0 * g.mp_phase_sigma_m)  # fmt: skip
    return NavConfig(
        gnss=g,
        motion="pv",
        pv_accel_psd_m2ps3=1.0 if kinematic else 1e-6,
        use_uwb=False,
        el_mask_rad=el_mask_rad,
        code_sigma_scale=3.0 if mode == "iono-free" else 1.0,
        init_clock_sigma_m=1e4,
    )


def _check_args(args) -> None:
    """Every flag checked before a file is read or the filter runs."""
    if not -5.0 <= args.el_mask < 90.0:
        raise UserError(f"--el-mask {args.el_mask} is outside [-5, 90) degrees")
    if args.tgd_nav and args.nav:
        raise UserError("--tgd-nav goes with --sp3 (a --nav file has its own TGD)")
    if args.ref is not None:
        import numpy as np

        ref = np.array(args.ref, dtype=float)
        if not np.all(np.isfinite(ref)) or not 6.0e6 < np.linalg.norm(ref) < 7.0e6:
            raise UserError("--ref is not a position near the Earth's surface")
    check_writable(args.json)
    check_writable(args.plot)


def solve(args) -> dict:
    """Run the filter over the file; the result (module docstring) with the solutions'
    times and ENU positions as numpy arrays under ``_t`` and ``_enu`` (for the plot)."""
    import numpy as np

    from coopnav_mav.core import frames, gnss_time
    from coopnav_mav.core.companion import CompanionConfig
    from coopnav_mav.core.feed import CompanionFeed, drive
    from coopnav_mav.core.obs_prep import prepare_epochs
    from coopnav_mav.core.types import NavSolution

    _check_args(args)
    obs, orbits, nav = _load(args)
    try:
        prepared = list(prepare_epochs(obs, orbits, args.mode, nav=nav))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    mode = prepared[0].mode if prepared else "L1"
    cfg = nav_config(mode, args.kinematic, math.radians(args.el_mask))
    # the companion's one feed, with no UGV: the same epoch rule as every other driver
    feed = CompanionFeed(CompanionConfig(nav=cfg, ugv_role="absent"), record=False)
    rows = []
    for ep in drive(feed, ([p.gnss, p.fix] for p in prepared)):
        sol = next((o for o in ep.outputs if type(o) is NavSolution), None)
        if sol is None:
            continue
        sig = np.sqrt(np.clip(np.diag(sol.pos_cov_enu_m2), 0.0, None))
        rows.append((sol.t_gps_s, sol.pos_ecef_m, sig, sol.num_sats_used))
    if not rows:
        raise UserError(f"{args.obs}: the filter never started (fewer than 4 usable satellites)")
    t = np.array([r[0] for r in rows])
    pos = np.array([r[1] for r in rows])
    mean = pos.mean(axis=0)
    lat, lon, h = (float(v) for v in frames.ecef2lla(mean))
    frame = frames.LocalFrame(lat, lon, h)
    enu = frame.ecef2enu(pos)
    out = {
        "file": str(args.obs),
        "orbits": str(args.nav or args.sp3),
        "mode": mode,
        "epochs": len(rows),
        "epochs_in_file": len(obs.epochs),
        "mean_ecef_m": [float(v) for v in mean],
        "mean_lla": [math.degrees(lat), math.degrees(lon), h],
        "std_enu_m": [float(v) for v in enu.std(axis=0)],
        "counters": {k: int(v) for k, v in feed.companion.nav.counters.items()},
        "solutions": [
            {
                "t_gps_s": float(ti),
                "utc": gnss_time.datetime_from_gps_s(float(ti), "utc").isoformat(),
                "pos_ecef_m": [float(v) for v in pi],
                "sigma_enu_m": [float(v) for v in si],
                "num_sats": int(ni),
            }
            for ti, pi, si, ni in rows
        ],
    }
    if args.ref is not None:
        ref = np.array(args.ref, dtype=float)
        d = frames.LocalFrame(*frames.ecef2lla(ref)).vec_ecef2enu(mean - ref)
        out["ref_ecef_m"] = [float(v) for v in ref]
        out["mean_minus_ref_enu_m"] = [float(v) for v in d]
        out["mean_minus_ref_3d_m"] = float(np.linalg.norm(d))
    out["_t"], out["_enu"] = t, enu
    return out


def run(args) -> int:
    solve_rtk.check_args(args)
    if args.base is not None:
        return solve_rtk.run(args)
    res = solve(args)
    t, enu = res.pop("_t"), res.pop("_enu")
    lat, lon, h = res["mean_lla"]
    print(
        f"{res['file']}: {res['epochs']} of {res['epochs_in_file']} epochs solved ({res['mode']})"
    )
    print(f"  mean  {lat:.8f} deg  {lon:.8f} deg  {h:.3f} m")
    print("  std E/N/U  " + "  ".join(f"{v:.2f}" for v in res["std_enu_m"]) + " m")
    if "mean_minus_ref_enu_m" in res:
        d = res["mean_minus_ref_enu_m"]
        print(
            f"  mean - ref E/N/U  {d[0]:.2f} {d[1]:.2f} {d[2]:.2f} m  (3D {res['mean_minus_ref_3d_m']:.2f} m)"
        )
    if args.json:
        write_json(args.json, res)
    if args.plot:
        import numpy as np

        from coopnav_mav.ui.solveplot import plot_solution

        try:
            plot_solution(
                args.plot,
                t - t[0],
                enu,
                np.array([s["sigma_enu_m"] for s in res["solutions"]]),
                res["file"],
            )
        except OSError as exc:
            raise UserError(f"cannot write {args.plot}: {exc.strerror}") from None
    return 0
