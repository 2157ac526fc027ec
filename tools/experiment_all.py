"""``coopnav experiment all --out DIR``: every table and figure of docs/results.md, regenerated.

Writes ``DIR/results/*.json`` and ``DIR/img/*.png`` (``--out docs`` rewrites the project's
own: ``docs/results.md`` shows them from ``docs/img``):

=========================================  =====================================  ==============
step                                       JSON                                   figures
=========================================  =====================================  ==============
``fig2``: pdop-reduction, 1000 runs        ``fig2_pdop_reduction.json``           ``fig2_pdop_reduction.png``
``uwb-gain``: parked UGV, with/without     ``uwb_gain.json``                      --
``uwb-indoor``: the TU Chemnitz data       ``uwb_indoor.json``                    ``uwb_indoor.png``
``tables``: :data:`TABLES`: Tables 1-2,    ``table_<c>_<s>.json``                 ``table_<c>_<s>_<figure>.png``
GPS and GNSS, building and urban canyon;                                          (Figs. 9-13)
GPS also the paper's regime, two UGVs and
the mapped street
=========================================  =====================================  ==============

and ``all.json``: the options and each step's wall time.  ``--only`` runs a subset.  Then
``DIR/results.md`` (every table with its intervals) and the README's results table are
written from the JSON (:mod:`coopnav_tools.results_md`); ``--from-json`` writes only those,
from the JSON already in ``DIR/results`` (no run).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path

from coopnav_mav.cliutil import UserError, check_writable, positive_int

from .outputs import check_dir_writable, make_dir, write_json

STEPS = ("fig2", "uwb-gain", "uwb-indoor", "tables")
TABLES = (
    *(("gps", s) for s in ("building", "urban-canyon", "paper-building", "paper-canyon",
                           "building-two-ugvs", "map-street")),
    ("gnss", "building"),
    ("gnss", "urban-canyon"),
)  # fmt: skip
"""(constellation, scenario) of each table ``all`` flies: the paper's Tables 1 (GPS) and 2
(multi-GNSS) in both scenarios; with GPS, the paper's regime, two UGVs and the mapped
street too (the multi-GNSS of those would double the run for little news)."""
DEFAULT_DATA = os.path.join("tests", "data", "uwb")


class AllError(UserError, ValueError):
    """A user's mistake (missing data folder, unwritable output): one line, exit 2."""


def _steps(text: str) -> tuple[str, ...]:
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in names if s not in STEPS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"choose from {', '.join(STEPS)} (got {text!r})")
    return names


def add_args(p: argparse.ArgumentParser) -> None:
    from .table import add_run_args

    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="results/, img/ and results.md go here (required)",
    )
    add_run_args(p)  # runs: per table, and uwb-gain's seeds
    p.add_argument(
        "--fig2-runs",
        type=positive_int,
        default=1000,
        metavar="N",
        help="pdop-reduction geometries (default 1000)",
    )
    p.add_argument(
        "--data",
        default=DEFAULT_DATA,
        metavar="DIR",
        help=f"the indoor UWB data (default {DEFAULT_DATA})",
    )
    p.add_argument(
        "--only",
        type=_steps,
        default=STEPS,
        metavar="LIST",
        help=f"a comma-separated subset of the steps (default {','.join(STEPS)})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--from-json", action="store_true",
                   help="run nothing: write DIR/results.md and the README's table from the "
                        "JSON already in DIR/results (default: run the steps first)")  # fmt: skip
    p.add_argument("--readme", metavar="FILE",
                   help="the README whose results table to refresh (default README.md beside "
                        "DIR, when it has the table's markers)")  # fmt: skip


def write_documents(args: argparse.Namespace) -> None:
    """``DIR/results.md`` and the README's results table from ``DIR/results/*.json``."""
    from .results_md import ResultsError, write

    readme = args.readme
    if readme is None:
        readme = os.path.join(os.path.dirname(os.path.abspath(args.out)), "README.md")
    try:
        for path in write(args.out, readme):
            print(f"all: wrote {path}", flush=True)
    except (ResultsError, OSError) as exc:
        raise AllError(str(exc)) from None


def run_all(args: argparse.Namespace) -> dict:
    """Run the chosen steps (module docstring), then write the documents; returns what
    ``all.json`` holds (None with ``--from-json``)."""
    check_dir_writable(args.out)
    if args.readme is not None:
        check_writable(args.readme)
    if args.from_json:
        write_documents(args)
        return None
    if "uwb-indoor" in args.only and not Path(args.data, "Indoor_UWB_Input.txt").is_file():
        raise AllError(
            f"no indoor UWB data in {args.data} (give --data DIR, or --only without uwb-indoor)"
        )
    if "tables" in args.only:  # the tables' own checks, before hours of other steps
        from .table import TableConfig

        TableConfig(
            "gps", "building", args.runs, args.seed, args.duration, filter_model=args.filter_model
        )
    res_dir, img_dir = os.path.join(args.out, "results"), os.path.join(args.out, "img")
    make_dir(res_dir)
    make_dir(img_dir)
    prog = not args.no_progress
    timing: dict[str, float] = {}

    def step(name: str, fn: Callable[[], None]) -> None:
        t0 = time.perf_counter()
        fn()
        timing[name] = round(time.perf_counter() - t0, 1)
        print(f"all: {name} done in {timing[name]:.0f} s", flush=True)

    if "fig2" in args.only:
        step("fig2", lambda: _fig2(args, res_dir, img_dir, prog))
    if "uwb-gain" in args.only:
        step("uwb-gain", lambda: _uwb_gain(args, res_dir))
    if "uwb-indoor" in args.only:
        step("uwb-indoor", lambda: _uwb_indoor(args, res_dir, img_dir))
    if "tables" in args.only:
        for c, s in TABLES:
            step(f"table_{c}_{s}", lambda c=c, s=s: _table(args, c, s, res_dir, img_dir, prog))
    out = {
        "steps": timing,
        "total_s": round(sum(timing.values()), 1),
        "runs": args.runs,
        "duration_s": args.duration,
        "seed": args.seed,
        "filter_model": args.filter_model,
        "workers": None if args.dask else args.workers,
        "dask": args.dask,
    }
    write_json(os.path.join(res_dir, "all.json"), out)
    write_documents(args)
    return out


def _fig2(args, res_dir: str, img_dir: str, prog: bool) -> None:
    from .experiment import plot_pdop_reduction, run_pdop_reduction

    res = run_pdop_reduction(args.fig2_runs, seed=args.seed, progress=prog)
    write_json(os.path.join(res_dir, "fig2_pdop_reduction.json"), res)
    plot_pdop_reduction(res, os.path.join(img_dir, "fig2_pdop_reduction.png"))


def _uwb_gain(args, res_dir: str) -> None:
    from .uwb_gain import run_uwb_gain

    seeds = range(args.seed, args.seed + args.runs)
    res = run_uwb_gain(
        seeds, args.duration, workers=args.workers if not args.dask else 2, model=args.filter_model
    )
    write_json(os.path.join(res_dir, "uwb_gain.json"), res)


def _uwb_indoor(args, res_dir: str, img_dir: str) -> None:
    from .uwb_indoor import plot_indoor, run_indoor

    res = run_indoor(args.data)
    write_json(os.path.join(res_dir, "uwb_indoor.json"),
               {k: v for k, v in res.items() if not k.startswith("_")})  # fmt: skip
    plot_indoor(res, os.path.join(img_dir, "uwb_indoor.png"))


def _table(args, constellation: str, scenario: str, res_dir: str, img_dir: str, prog: bool):
    from . import table, table_plots

    cfg = table.TableConfig(
        constellation, scenario, args.runs, args.seed, args.duration, filter_model=args.filter_model
    )
    res, results = table.run_table(cfg, workers=args.workers, dask=args.dask, progress=prog,
                                   record_seed=args.seed)  # fmt: skip
    name = f"table_{constellation}_{scenario}"
    write_json(os.path.join(res_dir, f"{name}.json"), res)
    records = {r["strategy"]: r["record"] for r in results if r["record"] is not None}
    tmp = os.path.join(img_dir, f".{name}")
    for path in table_plots.write_plots(res, records, tmp):
        os.replace(path, os.path.join(img_dir, f"{name}_{os.path.basename(path)}"))
    os.rmdir(tmp)
    table.print_table(res)
