"""``coopnav-sim generate``: write a simulated data set (with truth) to ``.npz`` and/or RINEX.

    coopnav-sim generate --scenario building --duration 600 --seed 3 --out run.npz \\
        [--rinex DIR] [--set constellation=gnss --set imu.preset=tactical ...] [--compress]

``--rinex DIR`` (created when missing) receives both receivers' observations and the sky's
navigation file as RINEX 3.04 and their true positions in RTKLIB's ``.pos`` format
(``uav.obs``, ``ugv.obs``, ``nav.rnx``, ``truth_uav.pos``, ``truth_ugv.pos``:
:mod:`sitl_sim.rinex`); at least one of ``--out`` and ``--rinex`` is needed.

``--scenario`` takes a preset name or a ``.toml`` path; ``--set KEY=VALUE`` overrides any
field (dotted names, TOML values: ``--set uav.height_agl_m=40``, ``--set nav_file="x.rnx"``;
a bare word is taken as a string).  Bad input -- unknown scenario, malformed TOML, bad
values, an unwritable output path -- gives one line on stderr and exit status 2.
"""

from __future__ import annotations

import os
import sys
import tomllib
from pathlib import Path

from coopnav_mav.cliutil import OneLineParser, UserError
from sitl_sim.dataset import DatasetError
from sitl_sim.rinex.record import prepare_dir
from sitl_sim.scenario import ScenarioError, load_scenario

PROG = "coopnav-sim generate"


def _parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise UserError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw  # a bare word: a string
        out[key.strip()] = value
    return out


def _check_writable(path: Path) -> None:
    parent = path.resolve().parent
    if path.is_dir():
        raise OSError(f"{path} is a directory")
    if not parent.is_dir():
        raise OSError(f"directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise OSError(f"{path} is not writable")


def build_parser() -> OneLineParser:
    ap = OneLineParser(
        prog=PROG,
        description="Write a simulated data set, with its truth, to .npz and/or RINEX "
        "(no network).",
    )
    ap.add_argument("--scenario", default="urban-canyon", metavar="NAME|FILE.toml",
                    help="a preset (urban-canyon, building, open-sky) or a scenario file "
                    "(default urban-canyon)")  # fmt: skip
    ap.add_argument("--duration", type=float, default=None, metavar="S",
                    help="seconds to simulate (default: the scenario's duration_s)")  # fmt: skip
    ap.add_argument("--seed", type=int, default=0, metavar="N",
                    help="draws the place, the time and every error (default 0)")  # fmt: skip
    ap.add_argument("--out", default=None, metavar="FILE.npz",
                    help="the data set: every stream, the truth, each error term")  # fmt: skip
    ap.add_argument("--rinex", default=None, metavar="DIR",
                    help="also write RINEX observations, navigation and truth files here")  # fmt: skip
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="replace one scenario value, e.g. constellation=gnss or "
                    "imu.preset=tactical (a TOML value; anything else is a string); repeatable")  # fmt: skip
    ap.add_argument("--compress", action="store_true", help="zip-deflate the arrays")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
        overrides = _parse_set(args.set)
        if args.duration is not None:
            if not args.duration > 0:
                raise UserError(f"--duration must be > 0, got {args.duration:g}")
            overrides["duration_s"] = args.duration
        if args.out is None and args.rinex is None:
            raise UserError("give --out FILE.npz, --rinex DIR or both")
        out = None if args.out is None else Path(args.out)
        if out is not None:
            _check_writable(out)
        rinex = None if args.rinex is None else prepare_dir(args.rinex)
        from sitl_sim.world import generate

        sc = load_scenario(args.scenario, seed=args.seed, **overrides)
        data = generate(sc, args.seed, sc.duration_s)
        if out is not None:
            data.save_npz(out, compress=args.compress)
        if rinex is not None:
            from sitl_sim.rinex import write_rinex

            write_rinex(data, rinex)
    except SystemExit as exc:  # the parser has printed its one line (or --help)
        return int(exc.code or 0)
    except (UserError, ScenarioError, DatasetError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    n_uwb = len(data["uwb.t_gps_s"])
    where = " and ".join(str(p) + ("/" if p is rinex else "") for p in (out, rinex) if p)
    print(
        f"wrote {where}: scenario {sc.name}, seed {args.seed}, {sc.duration_s:g} s, "
        f"{len(data['imu.t_gps_s'])} IMU samples, {len(data['gnss.uav.t_gps_s'])} GNSS epochs, "
        f"{n_uwb} UWB ranges"
    )
    return 0
