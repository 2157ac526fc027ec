"""The paper's experiments: ``coopnav experiment NAME [options]``.

Each experiment is a pure-ish ``run_*`` function returning a JSON-ready dict (tests call it
directly), a ``_add_*`` function declaring its flags and a ``_cmd_*`` handler that runs it,
prints a summary, and writes ``--json``/``--plot``.  They are listed in ``EXPERIMENTS``;
:func:`register` adds them all under one ``experiment`` subcommand.  Handlers return an
exit code; bad flags or values give one line on stderr and exit code 2.

* ``pdop-reduction`` (paper section 2.2, Fig. 2): how much one ranging source on the ground
  below a UAV can cut its PDOP, against the GNSS-only PDOP, over random places and times.
* ``uwb-gain``, ``uwb-indoor``: the UWB range's gain with a parked UGV; the indoor data set.
* ``table`` (Tables 1-2, Figs. 9-13): the strategies in closed loop (:mod:`coopnav_tools.table`).
* ``all``: every table and figure of docs/results.md (:mod:`coopnav_tools.experiment_all`).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from coopnav_mav.cliutil import OneLineParser, UserError, positive_float, positive_int
from coopnav_mav.core.enums import MASK_PRESETS

from .outputs import check_writable as _check_writable
from .outputs import save_figure as _save_figure
from .outputs import write_json as _write_json
from .progress import progress as _progress

if TYPE_CHECKING:  # ``coopnav experiment --help`` is built without numpy: imports are lazy
    import numpy as np

    from coopnav_mav.core import masks

Handler = Callable[[argparse.Namespace], int]
HELP = "the paper's experiments and ours: pdop-reduction, uwb-gain, uwb-indoor, table, all"


class ExperimentError(UserError):
    """A user's mistake (bad value, unwritable file): one line on stderr, exit 2."""


# --------------------------------------------------------------------------------------
# shared plumbing


# --------------------------------------------------------------------------------------
# pdop-reduction (paper section 2.2, Fig. 2)

PDOP_BIN_EDGES = (0.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0, math.inf)
"""Bins of GNSS-only PDOP for the medians; the last is open (``pdop_hi`` null in JSON)."""


@dataclass(frozen=True, slots=True)
class PdopReductionConfig:
    runs: int = 1000
    mask: str = "building"
    grid_m: float = 25.0
    step_m: float = 1.0
    uav_height_m: float = 30.0
    seed: int = 0

    def __post_init__(self) -> None:
        if int(self.runs) != self.runs or self.runs < 1:
            raise ExperimentError(f"runs must be an integer >= 1 (got {self.runs!r})")
        if self.mask not in MASK_PRESETS:
            raise ExperimentError(
                f"unknown mask {self.mask!r} (choose from {', '.join(MASK_PRESETS)})"
            )
        for name in ("grid_m", "step_m", "uav_height_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ExperimentError(f"{name} must be a finite number > 0 (got {v!r})")
        if self.step_m > self.grid_m:
            raise ExperimentError(f"step ({self.step_m} m) exceeds the grid ({self.grid_m} m)")


def _mask_for(name: str, facing_rad: float, uav_height_m: float) -> masks.Mask:
    """The preset with its wall (or street) turned to ``facing_rad``."""
    from coopnav_mav.core import masks

    if name == "building":
        return masks.preset(name, wall_az_rad=facing_rad)
    if name == "urban-canyon":
        return masks.preset(name, street_heading_rad=facing_rad, rx_height_m=uav_height_m)
    return masks.preset(name)


def pdop_reduction_sample(
    G: np.ndarray, grid_enu_m: np.ndarray
) -> tuple[float, float, float] | None:
    """(GNSS-only PDOP, largest and smallest % reduction over the grid) or None if ``G`` is
    degenerate.  Reduction = ``100 (PDOP_gnss - PDOP_aug) / PDOP_gnss`` (the paper's);
    the UAV is at the ENU origin and the ranging source at each grid point."""
    import numpy as np

    from coopnav_mav.core import dop

    base = dop.dops(G)
    if not base.ok or not math.isfinite(base.pdop):
        return None
    aug = dop.augmented_pdop_grid(G, np.zeros(3), grid_enu_m)
    red = 100.0 * (base.pdop - aug) / base.pdop
    return base.pdop, float(red.max()), float(red.min())


def bin_reductions(samples: list[dict], edges=PDOP_BIN_EDGES) -> list[dict]:
    """Median largest/smallest reduction per GNSS-only PDOP bin (non-empty bins only)."""
    import numpy as np

    if not samples:
        return []
    p = np.array([s["pdop_gnss"] for s in samples])
    mx = np.array([s["max_reduction_pct"] for s in samples])
    mn = np.array([s["min_reduction_pct"] for s in samples])
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (p >= lo) & (p < hi)
        if not np.any(sel):
            continue
        out.append(
            {
                "pdop_lo": lo,
                "pdop_hi": None if math.isinf(hi) else hi,
                "max_reduction_pct_median": float(np.median(mx[sel])),
                "min_reduction_pct_median": float(np.median(mn[sel])),
                "n": int(sel.sum()),
            }
        )
    return out


def run_pdop_reduction(
    runs: int = 1000,
    mask: str = "building",
    grid_m: float = 25.0,
    step_m: float = 1.0,
    uav_height_m: float = 30.0,
    seed: int = 0,
    progress: bool = True,
) -> dict:
    """The paper's Fig. 2 Monte Carlo.

    Each run draws a place and GPS time (``sitl_sim.sampling.draw_origin_time``) and a wall
    facing uniform in [0, 2 pi); the UAV is ``uav_height_m`` above the drawn ground; the
    nominal 24-satellite GPS is masked by the preset; the ranging source is at each point of
    a ``grid_m`` square ground grid (``step_m`` spacing) centred under the UAV.  Runs whose
    GNSS-only geometry is degenerate (fewer than four satellites, coplanar) are counted in
    ``skipped``.  Raises :class:`ExperimentError` on bad values."""
    import numpy as np

    from coopnav_mav.core import dop, frames
    from coopnav_mav.core.orbits import NominalConstellation
    from sitl_sim.sampling import draw_origin_time

    cfg = PdopReductionConfig(runs, mask, grid_m, step_m, uav_height_m, seed)
    rng = np.random.default_rng(cfg.seed)
    constellation = NominalConstellation(("G",))
    grid = dop.ground_grid(cfg.grid_m, cfg.step_m, up_m=-cfg.uav_height_m)
    samples: list[dict] = []
    skipped = 0
    with _progress(progress, cfg.runs, "pdop-reduction") as advance:
        for _ in range(cfg.runs):
            ot = draw_origin_time(rng)
            facing = float(rng.uniform(0.0, 2.0 * np.pi))
            rx = frames.lla2ecef(ot.lat_rad, ot.lon_rad, ot.h_m + cfg.uav_height_m)
            sats = constellation.states(ot.t_gps_s)
            az, el, _ = frames.azel(sats.pos_ecef_m, rx)
            vis = _mask_for(cfg.mask, facing, cfg.uav_height_m).visible(az, el)
            G = dop.geometry_matrix(frames.enu_from_azel(az[vis], el[vis]))
            res = pdop_reduction_sample(G, grid)
            if res is None:
                skipped += 1
            else:
                samples.append(
                    {"pdop_gnss": res[0], "max_reduction_pct": res[1], "min_reduction_pct": res[2]}
                )
            advance()
    return {
        "runs": cfg.runs,
        "skipped": skipped,
        "config": {
            "mask": cfg.mask,
            "grid_m": cfg.grid_m,
            "step_m": cfg.step_m,
            "uav_height_m": cfg.uav_height_m,
            "seed": cfg.seed,
            "constellation": "nominal GPS (24 slots)",
        },
        "samples": samples,
        "binned": bin_reductions(samples),
    }


def plot_pdop_reduction(result: dict, path: str, xmax: float = 30.0) -> None:
    """Fig. 2 as the paper draws it: % reduction against GNSS-only PDOP, the best- and the
    worst-placed source, with the binned medians."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result["samples"]
    p = np.array([x["pdop_gnss"] for x in s])
    mx = np.array([x["max_reduction_pct"] for x in s])
    mn = np.array([x["min_reduction_pct"] for x in s])
    c = result["config"]
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    shown = p <= xmax
    ax.scatter(p[shown], mx[shown], s=9, c="tab:blue", alpha=0.6, label="max reduction")
    ax.scatter(p[shown], mn[shown], s=9, c="tab:red", marker="x", alpha=0.5, label="min reduction")
    # Medians drawn at each bin's median PDOP (not its midpoint), bins of 3 or more only.
    mid, b = [], []
    for x in result["binned"]:
        in_bin = (p >= x["pdop_lo"]) & (p < (x["pdop_hi"] or math.inf))
        if x["n"] >= 3 and float(np.median(p[in_bin])) <= xmax:
            mid.append(float(np.median(p[in_bin])))
            b.append(x)
    if b:
        ax.plot(
            mid,
            [x["max_reduction_pct_median"] for x in b],
            "-o",
            c="navy",
            ms=4,
            label="median max (per PDOP bin)",
        )
        ax.plot(
            mid,
            [x["min_reduction_pct_median"] for x in b],
            "-s",
            c="darkred",
            ms=4,
            label="median min (per PDOP bin)",
        )
    ax.set_xlim(0.0, min(xmax, float(p.max()) * 1.05) if p.size else xmax)
    ax.set_ylim(0.0, 100.0)
    ax.set_xlabel("GNSS-only PDOP")
    ax.set_ylabel("PDOP reduction (%)")
    beyond = int((~shown).sum())
    ax.set_title(
        f"One ranging source on a {c['grid_m']:g} m grid, {c['uav_height_m']:g} m below the UAV\n"
        f"{c['mask']} mask, {len(s)} geometries ({result['skipped']} degenerate skipped"
        + (f", {beyond} with PDOP > {xmax:g} not shown)" if beyond else ")"),
        fontsize=10,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    try:
        _save_figure(fig, path)
    finally:
        plt.close(fig)


def _print_binned(result: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"PDOP reduction, {len(result['samples'])} geometries")
    for col in ("GNSS PDOP", "n", "median max %", "median min %"):
        t.add_column(col, justify="right")
    for b in result["binned"]:
        hi = "inf" if b["pdop_hi"] is None else f"{b['pdop_hi']:g}"
        t.add_row(
            f"{b['pdop_lo']:g}-{hi}",
            str(b["n"]),
            f"{b['max_reduction_pct_median']:.1f}",
            f"{b['min_reduction_pct_median']:.1f}",
        )
    Console().print(t)


def _add_pdop_reduction(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=positive_int, default=1000, metavar="N",
                   help="random places and times (default 1000)")  # fmt: skip
    p.add_argument(
        "--mask",
        choices=MASK_PRESETS,
        default="building",
        metavar="PRESET",
        help=f"sky mask ({', '.join(MASK_PRESETS)}; default building)",
    )
    p.add_argument(
        "--grid",
        type=positive_float,
        default=25.0,
        metavar="SIZE_M",
        help="side of the square ground grid under the UAV (default 25)",
    )
    p.add_argument(
        "--step", type=positive_float, default=1.0, metavar="M", help="grid spacing (default 1)"
    )
    p.add_argument(
        "--uav-height",
        type=positive_float,
        default=30.0,
        metavar="M",
        help="UAV height above the ground grid (default 30)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="draws the places, times and wall azimuths (default 0)")  # fmt: skip
    p.add_argument("--json", metavar="FILE", help="write the samples and binned medians")
    p.add_argument("--plot", metavar="FILE.png", help="draw the paper's Fig. 2")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _cmd_pdop_reduction(args: argparse.Namespace) -> int:
    _check_writable(args.json)
    _check_writable(args.plot)
    res = run_pdop_reduction(
        args.runs,
        args.mask,
        args.grid,
        args.step,
        args.uav_height,
        args.seed,
        progress=not args.no_progress,
    )
    _print_binned(res)
    if args.json:
        _write_json(args.json, res)
    if args.plot:
        if not res["samples"]:
            raise ExperimentError("no usable geometry to plot (every run was degenerate)")
        plot_pdop_reduction(res, args.plot)
    return 0


# --------------------------------------------------------------------------------------
# registry and argparse wiring


def _cmd_uwb_gain(args: argparse.Namespace) -> int:
    from coopnav_tools import uwb_gain

    _check_writable(args.json)
    seeds = range(args.seed, args.seed + args.runs)
    over = {} if args.frequencies is None else {"frequencies": args.frequencies}
    res = uwb_gain.run_uwb_gain(seeds, args.duration, workers=args.workers, oracle=args.oracle,
                                overrides=over, model=args.filter_model,
                                filter=args.filter)  # fmt: skip
    uwb_gain.print_summary(res)
    if args.json:
        _write_json(args.json, res)
    return 0


def _add_uwb_gain(p: argparse.ArgumentParser) -> None:
    from coopnav_tools import uwb_gain

    uwb_gain.add_args(p)


def _cmd_uwb_indoor(args: argparse.Namespace) -> int:
    from coopnav_tools import uwb_indoor

    _check_writable(args.json)
    _check_writable(args.plot)
    res = uwb_indoor.run_indoor(args.data)
    print(
        f"indoor UWB ({res['ranges']} ranges, {res['duration_s']:.0f} s): 2D RMS "
        f"{res['rms_2d_m']:.3f} m (max {res['max_2d_m']:.2f}), NEES inside {res['nees_2dof_in_99pc']:.0%}; "
        f"textbook EKF {res['ekf_rms_2d_m']:.3f} m, trilateration {res['trilateration_rms_2d_m']:.3f} m"
    )
    if args.plot:
        uwb_indoor.plot_indoor(res, args.plot)
    if args.json:
        _write_json(args.json, {k: v for k, v in res.items() if not k.startswith("_")})
    return 0


def _add_uwb_indoor(p: argparse.ArgumentParser) -> None:
    from coopnav_tools import uwb_indoor

    uwb_indoor.add_args(p)


def _add_table(p: argparse.ArgumentParser) -> None:
    from coopnav_tools import table

    table.add_args(p)


def _cmd_table(args: argparse.Namespace) -> int:
    from coopnav_tools import table, table_plots

    from .outputs import check_dir_writable

    _check_writable(args.json)
    check_dir_writable(args.plots)
    cfg = table.TableConfig(args.constellation, args.scenario, args.runs, args.seed,
                            args.duration, args.strategies, args.filter_model,
                            filter=args.filter, use_range=not args.no_range,
                            frequencies=args.frequencies)  # fmt: skip
    res, results = table.run_table(
        cfg,
        workers=args.workers,
        dask=args.dask,
        progress=not args.no_progress,
        record_seed=args.seed if args.plots else None,
    )
    table.print_table(res)
    if args.json:
        _write_json(args.json, res)
    if args.plots:
        records = {r["strategy"]: r["record"] for r in results if r["record"] is not None}
        table_plots.write_plots(res, records, args.plots)
    return 0


def _add_all(p: argparse.ArgumentParser) -> None:
    from coopnav_tools import experiment_all

    experiment_all.add_args(p)


def _cmd_all(args: argparse.Namespace) -> int:
    from coopnav_tools import experiment_all

    experiment_all.run_all(args)
    return 0


EXPERIMENTS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None], Handler]] = {
    "pdop-reduction": (
        "paper Fig. 2: PDOP cut by one ranging source vs GNSS-only PDOP",
        _add_pdop_reduction,
        _cmd_pdop_reduction,
    ),
    "uwb-gain": (
        "the UAV's 3D RMS with no UGV and with a parked UGV's UWB range",
        _add_uwb_gain,
        _cmd_uwb_gain,
    ),
    "uwb-indoor": (
        "the TU Chemnitz indoor UWB data set through the navigator's range update",
        _add_uwb_indoor,
        _cmd_uwb_indoor,
    ),
    "table": (
        "paper Tables 1-2, Figs. 9-13: the UGV strategies in closed loop, Monte Carlo",
        _add_table,
        _cmd_table,
    ),
    "all": (
        "every table and figure of docs/results.md (JSON, PNG and the page), or the page alone",
        _add_all,
        _cmd_all,
    ),
}


def _guarded(handler: Handler, prog: str) -> Handler:
    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except UserError as exc:  # ExperimentError, OutputError and each tool's own
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 2

    return run


def _no_experiment(parser: argparse.ArgumentParser) -> Handler:
    def run(args: argparse.Namespace) -> int:
        names = ", ".join(EXPERIMENTS)
        print(f"{parser.prog}: error: name an experiment ({names})", file=sys.stderr)
        return 2

    return run


def register(subparsers, only: str | None = "*") -> argparse.ArgumentParser:
    """Add ``experiment`` (and one sub-subcommand per experiment) to a CLI's subparsers.

    Every leaf sets ``func``: ``args.func(args)`` runs it and returns the exit code.  The
    subparsers must come from a :class:`~coopnav_mav.cliutil.OneLineParser` (one-line errors).
    ``only``: the experiment whose flags to declare (``"*"`` all of them; None none, for
    the list alone): declaring one imports its module."""
    ep = subparsers.add_parser(
        "experiment", help=HELP, description=f"{HELP}: coopnav experiment NAME [options]."
    )
    ep.set_defaults(func=_no_experiment(ep))
    sub = ep.add_subparsers(dest="experiment", metavar="NAME", parser_class=OneLineParser)
    for name, (help_text, add_args, handler) in EXPERIMENTS.items():
        sp = sub.add_parser(name, help=help_text, description=help_text, strict=True)
        if only in ("*", name):
            add_args(sp)
        sp.set_defaults(func=_guarded(handler, sp.prog))
    return ep


def main(argv: list[str] | None = None) -> int:
    """``python -m coopnav_tools.experiment NAME ...`` (the same as ``coopnav experiment NAME ...``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    name = next((a for a in argv if not a.startswith("-")), None)  # the experiment's name
    ap = OneLineParser(prog="coopnav")
    register(ap.add_subparsers(dest="command", parser_class=OneLineParser),
             only=name if name in EXPERIMENTS else None)  # fmt: skip
    args = ap.parse_args(["experiment", *argv])
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
