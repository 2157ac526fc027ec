"""``coopnav run`` and ``coopnav demo``: the companion application's command lines.

* ``coopnav run --uav URL --ugv URL [--ugv URL2] [...]`` runs the companion against a UAV
  and one or two UGVs (the simulator, or real ones: the same code; two UGVs are planned
  together, the second is MAVLink system 3);
* ``coopnav demo [...]`` starts ``coopnav-sim`` as a child process (``python -m
  sitl_sim``: the flight path never imports the simulator) on free UDP ports of
  127.0.0.1 and runs the companion against it, with the dashboard; both stop cleanly.

A user's mistake (a bad URL, a port in use, a missing or bad config file, a bad signing
key, an output that cannot be written) is one line on stderr and exit status 2.  As a
service (docs/service.md): a "listening on" line at start, a progress line every 30 s when
headless, and the run ends, with the summary written and the tlog closed, on the
simulator's FINISHED or ``--duration`` (counted from the first epoch; status 0), SIGTERM
(0), Ctrl-C/SIGINT (130, after the same clean shutdown), or no vehicle heard within
``--wait`` (1); the summary line says which.  The configuration is ``--config``, else
``$COOPNAV_CONFIG``, else ``/etc/coopnav/coopnav.toml`` when it exists, else the defaults.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import tempfile

from coopnav_mav.cliutil import UserError, check_writable, positive_float
from coopnav_mav.core.enums import (
    DIFFERENTIAL_MODES,
    OUTPUTS,
    PLANNER_STRATEGIES,
    SIM_CLOCKS,
    UGV_BACKENDS,
    UGV_ROLES,
)

EXIT_RUNTIME = 1
EXIT_SIGINT = 130
CONFIG_ENV = "COOPNAV_CONFIG"
SYSTEM_CONFIG = "/etc/coopnav/coopnav.toml"

# coopnav demo: the building beside its wall (half the sky blocked below 50 deg), the UGV
# driving to where its range helps most (feasible), at a real place (the paper's home);
# the seed draws the time, the wall's azimuth and the UGV's start.  README.md gives what
# it shows.
DEMO_SCENARIO = "building"
# seed 7: the UGV drives from the start (on some seeds it first backs out of the keep-out the
# estimate's uncertainty inflates, on a few the keep-out holds it: where the UAV may be
# surrounds it)
DEMO_SEED = 7
DEMO_DURATION_S = 240.0
DEMO_SPEED = 4.0
DEMO_CLOCK = "realtime"
DEMO_PLACE = "West Virginia University, Morgantown, WV"
DEMO_LLA = (39.6295, -79.9559, 300.0)  # deg, deg, m (ellipsoidal)
CHILD_EXIT_GRACE_S = 5.0
SIM_CHECK_TIMEOUT_S = 60.0

URL_HELP = "udpin:HOST:PORT (listen), udpout:HOST:PORT (send), tcp:HOST:PORT or DEVICE,BAUD"
ROLE_HELP = (
    "planned: the planner steers the UGV; parked: a ranging anchor, never "
    "commanded; absent: no UGV, no range (default: the config file's, else planned)"
)
STRATEGY_HELP = (
    "how the planner moves the UGV: greedy, regional (the paper's) or feasible "
    "(ours) (default: the config file's, else feasible)"
)
BACKEND_HELP = (
    "how the UGV is commanded: pymavlink (our own MAVLink messages) or mavsdk "
    "(MAVSDK's goto_location over the same link) (default pymavlink)"
)


def _common(p: argparse.ArgumentParser, duration_help: str) -> None:
    p.add_argument("--ugv-role", choices=UGV_ROLES, default=None, help=ROLE_HELP)
    p.add_argument("--strategy", choices=PLANNER_STRATEGIES, default=None, help=STRATEGY_HELP)
    p.add_argument("--differential", choices=DIFFERENTIAL_MODES, default=None,
                   help="auto: double differences with the UGV's raw GNSS whenever it "
                        "arrives, integer ambiguities fixed with the range; off: the UAV's "
                        "receiver alone (default: the config file's, else auto)")  # fmt: skip
    p.add_argument("--ugv-backend", choices=UGV_BACKENDS, default="pymavlink", help=BACKEND_HELP)
    p.add_argument("--summary-json", metavar="FILE",
                   help="write the run's summary here (default: none)")  # fmt: skip
    p.add_argument("--headless", action="store_true",
                   help="no dashboard: a progress line every 30 s on stderr instead (also "
                   "when stdout is not a terminal)")  # fmt: skip
    p.add_argument("--duration", type=positive_float, metavar="S", help=duration_help)
    p.add_argument("--tlog", metavar="FILE",
                   help="record every frame in and out, MAVProxy's format (default: none)")  # fmt: skip
    p.add_argument("--export", metavar="DIR",
                   help="at the end, write the run for other viewers: MCAP (Foxglove, "
                   "PlotJuggler), RTKLIB .pos, GeoJSON and CSV (default: none)")  # fmt: skip
    p.add_argument("--map", metavar="FILE.geojson",
                   help="building footprints the UGV must keep out of (GeoJSON: OpenStreetMap "
                        "buildings, longitude/latitude; default: the scenario's, else none)")  # fmt: skip


def register(sub) -> None:
    run = sub.add_parser("run", help="the companion against a UAV and a UGV (MAVLink)",
                         description="Run the companion computer: UWB-augmented GNSS/INS for "
                         "the UAV, guided waypoints for the UGV.", strict=True)  # fmt: skip
    run.add_argument("--uav", required=True, metavar="URL", help=f"the UAV's link: {URL_HELP}")
    run.add_argument("--ugv", required=True, action="append", metavar="URL",
                     help=f"the UGV's link: {URL_HELP}; twice for two UGVs (the second is "
                          "MAVLink system 3)")  # fmt: skip
    run.add_argument("--arm", action="store_true",
                     help="switch the UGV to GUIDED and arm it (default: wait for the operator "
                     "to; the UGV is steered only while GUIDED and armed)")  # fmt: skip
    run.add_argument("--signing-key", metavar="HEX|FILE",
                     help="MAVLink 2 signing key: 64 hex digits, or a file holding them or "
                     "32 raw bytes (default: no signing)")  # fmt: skip
    run.add_argument("--output", action="append", choices=OUTPUTS, default=[], metavar="KIND",
                     help="send the fused solution to the UAV's autopilot as odometry "
                     "(ODOMETRY: ArduPilot, PX4), gps-input (GPS_INPUT: ArduPilot), "
                     "global-position-sensor (GLOBAL_POSITION_SENSOR: PX4) or none; "
                     "repeatable (default none)")  # fmt: skip
    run.add_argument("--output-rate", type=positive_float, default=10.0, metavar="HZ",
                     help="how often (default 10 Hz: the INS between GNSS epochs)")  # fmt: skip
    run.add_argument("--inject-gps-input", action="store_true",
                     help="the same as --output gps-input")  # fmt: skip
    run.add_argument("--config", metavar="FILE.toml",
                     help=f"filter, planner, companion settings (default: ${CONFIG_ENV}, else "
                     f"{SYSTEM_CONFIG} if it exists, else the built-in defaults)")  # fmt: skip
    run.add_argument("--wait", type=positive_float, metavar="S",
                     help="give up (exit status 1) when no vehicle is heard within S seconds "
                     "(default: wait for ever)")  # fmt: skip
    _common(run, "seconds of flight to run, from the first GNSS epoch (default: until "
                 "the simulator finishes, SIGTERM or Ctrl-C)")  # fmt: skip
    run.set_defaults(func=run_command)

    demo = sub.add_parser("demo", help="the companion against the simulator, with the dashboard",
                          description="Start coopnav-sim and the companion against it over "
                          "UDP on 127.0.0.1.", strict=True)  # fmt: skip
    demo.add_argument("--scenario", default=DEMO_SCENARIO, metavar="NAME|FILE.toml",
                      help="a preset (building, urban-canyon, open-sky, building-two-ugvs...) "
                      f"or a scenario file (default {DEMO_SCENARIO})")  # fmt: skip
    demo.add_argument("--constellation", default=None, metavar="LIST",
                      help="gps, gnss (GPS, Galileo, GLONASS, BeiDou) or system letters such "
                      "as G,E (default: the scenario's)")  # fmt: skip
    demo.add_argument("--seed", type=int, default=DEMO_SEED, metavar="N",
                      help="draws the time, the wall or street and the UGV's start, and every "
                      f"error of the simulation (default {DEMO_SEED})")  # fmt: skip
    demo.add_argument("--lla", type=float, nargs=3, default=None,
                      metavar=("LAT_DEG", "LON_DEG", "H_M"),
                      help="where to fly (default, for a preset: "
                      f"{' '.join(f'{v:g}' for v in DEMO_LLA)}, {DEMO_PLACE}; a scenario "
                      "file's own place, or one drawn from the seed)")  # fmt: skip
    demo.add_argument("--clock", choices=SIM_CLOCKS, default=DEMO_CLOCK,
                      help="realtime: paced by --speed; lockstep: as fast as the CPU allows, "
                      f"the same numbers every run (default {DEMO_CLOCK})")  # fmt: skip
    demo.add_argument(
        "--speed",
        type=positive_float,
        default=DEMO_SPEED,
        metavar="X",
        help=f"times real time, with --clock realtime (default {DEMO_SPEED:g})",
    )
    demo.add_argument("--ugvs", type=int, choices=(1, 2), default=1,
                      help="UGVs the scenario has (2: e.g. --scenario building-two-ugvs; "
                      "default 1)")  # fmt: skip
    demo.add_argument("--config", metavar="FILE.toml",
                      help="filter, planner, companion settings, as coopnav run --config "
                      "(default: the built-in defaults)")  # fmt: skip
    _common(demo, f"seconds of flight (default {DEMO_DURATION_S:g})")
    demo.set_defaults(func=demo_command)


# ------------------------------------------------------------------------- checks
def _key(spec: str | None) -> bytes | None:
    if spec is None:
        return None
    from coopnav_mav.link.signing import SigningKeyError, parse_key

    try:
        return parse_key(spec)
    except SigningKeyError as exc:
        raise UserError(str(exc)) from None


def config_path(given: str | None) -> str | None:
    """The configuration file: ``--config``, else ``$COOPNAV_CONFIG`` (which must exist),
    else :data:`SYSTEM_CONFIG` when it exists, else None (the defaults)."""
    if given is not None:
        return given
    env = os.environ.get(CONFIG_ENV)
    if env:
        if not os.path.isfile(env):
            raise UserError(f"${CONFIG_ENV} names {env}, which is not a file")
        return env
    return SYSTEM_CONFIG if os.path.isfile(SYSTEM_CONFIG) else None


def _companion_config(path: str | None, args, n_ugvs: int = 1):
    """The companion's configuration: the file's, the flags', one or two UGVs (the second,
    ``ugv2``, ranging with anchor id 3), the map's buildings."""
    from dataclasses import replace

    from coopnav_mav.app.config import companion_config
    from coopnav_mav.tomlconfig import ConfigError

    try:
        cfg = companion_config(path, args.strategy, ugv_role=args.ugv_role,
                               differential=args.differential)  # fmt: skip
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    if n_ugvs == 2:
        cfg = replace(cfg, ugvs=("ugv", "ugv2"), anchor_ids=(2, 3))
    if args.map is not None:
        from coopnav_mav.mapfile import load_map

        cfg = replace(cfg, site_map=load_map(args.map))  # MapError: a UserError
    return cfg


def _console(headless: bool):
    if headless or not sys.stdout.isatty():
        return None
    from rich.console import Console

    return Console()


def _open_app(opts, cfg, console):
    from coopnav_mav.app.runner import CompanionApp
    from coopnav_mav.link.transports import LinkError

    try:
        return CompanionApp(opts, cfg, console=console)
    except LinkError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:  # the tlog
        raise UserError(f"cannot write {exc.filename}: {exc.strerror}") from None
    except Exception as exc:  # e.g. MAVSDK's library failing to start: one line still
        raise UserError(f"cannot start: {type(exc).__name__}: {exc}") from None


@contextlib.contextmanager
def _signals(app):
    """SIGINT and SIGTERM end the run cleanly (the main thread only)."""
    if threading_main():
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in old:
            signal.signal(s, lambda n, _f: app.stop(signal.Signals(n).name))
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)
    else:
        yield


def threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _run(app, prog: str) -> int | None:
    """Run the app under the signal handlers; its exit status (None: an internal error,
    said in one line)."""
    with _signals(app):
        try:
            code = app.run()
        except Exception as exc:  # not a user mistake: one line that says what
            print(f"{prog}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return None
    return EXIT_SIGINT if app.stopped_by == "SIGINT" else code


def _listening(prog: str, opts, config: str | None) -> None:
    """The service's first line: where it listens (or sends), and its configuration."""

    def where(url: str) -> str:
        kind = url.split(":", 1)[0]
        return ("listening on " if kind in ("udpin", "udp", "tcpin") else "") + url

    ugvs = ", ".join(f"{n.upper()} link {where(u)}" for n, u in opts.ugv_urls.items())
    print(f"{prog}: UAV link {where(opts.uav_url)}, {ugvs}; config {config or 'defaults'}",
          file=sys.stderr, flush=True)  # fmt: skip


def _report(app, prog: str) -> None:
    from coopnav_mav.ui.summary import summary_line

    s = app.summary or {}
    # waypoints are confirmed by the target the UGV reports (Rover acks no
    # SET_POSITION_TARGET), COMMAND_ACKs answer only mode and arming commands
    sups = getattr(app, "sups", {})
    confirmed = sum(s.counters["target_confirmed"] for s in sups.values())
    print(
        f"{prog}: {app.end_reason or app.status}; {summary_line(s)}; "
        f"{s.get('waypoints_sent', 0)} waypoints ({confirmed} confirmed by the UGV's target "
        f"report), {s.get('acks', 0)} command acks",
        file=sys.stderr,
    )
    ex = getattr(app, "exported", None)
    if ex is not None and ex.written:
        names = ", ".join(os.path.basename(p) for p in ex.written)
        print(f"{prog}: export in {os.path.dirname(ex.written[0])}: {names}", file=sys.stderr)


# ------------------------------------------------------------------------- commands
def _options(args, uav: str, ugvs: list[str], **kw):
    from coopnav_mav.app.runner import AppOptions
    from coopnav_mav.link.transports import LinkError, parse_url

    if not 1 <= len(ugvs) <= 2:
        raise UserError("--ugv: one or two UGV links")
    for url in (uav, *ugvs):
        try:
            parse_url(url)
        except LinkError as exc:
            raise UserError(str(exc)) from None
    check_writable(args.summary_json)
    check_writable(args.tlog)
    if args.export is not None:
        from coopnav_mav.export import check_export

        check_export(args.export)  # the packages it needs, and the directory
    return AppOptions(uav_url=uav, ugv_url=ugvs[0], ugv2_url=ugvs[1] if len(ugvs) > 1 else None,
                      tlog=args.tlog, summary_json=args.summary_json, duration_s=args.duration,
                      ugv_backend=args.ugv_backend, export_dir=args.export, **kw)  # fmt: skip


def _outputs(names: list[str]) -> tuple[str, ...]:
    from coopnav_mav.app.outputs import parse_outputs

    try:
        return parse_outputs(names)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def run_command(args) -> int:
    key = _key(args.signing_key)
    path = config_path(args.config)
    cfg = _companion_config(path, args, len(args.ugv))
    console = _console(args.headless)
    opts = _options(
        args, args.uav, args.ugv, signing_key=key,
        outputs=_outputs(args.output + ["gps-input"] * args.inject_gps_input),
        output_hz=args.output_rate, arm=args.arm, wait_s=args.wait, progress=console is None,
    )  # fmt: skip
    app = _open_app(opts, cfg, console)
    _listening("coopnav run", opts, path)
    code = _run(app, "coopnav run")
    if code is None:
        return EXIT_RUNTIME
    _report(app, "coopnav run")
    return code


def _sim_argv(args, duration_s: float, lla) -> list[str]:
    """The simulator's command line: ``python -m sitl_sim`` (a child process: the flight
    path never imports the simulator) with the demo's scenario, seed and place."""
    argv = [sys.executable, "-m", "sitl_sim", "--scenario", args.scenario, "--seed",
            str(args.seed), "--duration", f"{duration_s:g}"]  # fmt: skip
    if args.constellation is not None:
        argv += ["--constellation", args.constellation]
    if lla is not None:
        argv += [f"--set=lat_deg={lla[0]!r}", f"--set=lon_deg={lla[1]!r}", f"--set=h_m={lla[2]!r}"]
    if getattr(args, "map", None) is not None:
        argv += ["--map", args.map]
    return argv


def _check_simulation(argv: list[str], n_ugvs: int = 1) -> None:
    """The simulator checks the scenario and the demo's options (``--check``: it loads and
    resolves the scenario, then exits) before anything starts: a bad one is its one line."""
    check = [*argv, "--check", "--uav", "udpout:127.0.0.1:9",
             *["--ugv", "udpout:127.0.0.1:9"] * n_ugvs]  # fmt: skip
    try:
        r = subprocess.run(check, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                           timeout=SIM_CHECK_TIMEOUT_S)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise UserError(f"cannot start the simulator: {exc}") from None
    if r.returncode != 0:
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        why = lines[-1] if lines else f"exit status {r.returncode}"
        raise UserError(why.removeprefix("coopnav-sim: error: "))


def demo_command(args) -> int:
    duration = args.duration if args.duration is not None else DEMO_DURATION_S
    preset = not args.scenario.endswith(".toml")
    lla = tuple(args.lla) if args.lla is not None else (DEMO_LLA if preset else None)
    sim = _sim_argv(args, duration, lla)
    cfg = _companion_config(args.config, args, args.ugvs)
    console = _console(args.headless)
    from coopnav_mav.link.transports import free_udp_port

    if lla is None:
        where = "the scenario's place"
    else:
        where = DEMO_PLACE if lla == DEMO_LLA else f"{lla[0]:.4f}, {lla[1]:.4f}"
    args.duration = None  # the simulator ends the run (FINISHED)
    pu, pgs = free_udp_port(), [free_udp_port() for _ in range(args.ugvs)]
    opts = _options(args, f"udpin:127.0.0.1:{pu}", [f"udpin:127.0.0.1:{p}" for p in pgs],
                    progress=console is None, arm=True,
                    site=f"{args.scenario} at {where}")  # fmt: skip
    _check_simulation(sim, args.ugvs)
    # the demo is the UGV's operator: its Rover boots in HOLD, disarmed, and the demo
    # switches it to GUIDED and arms it (coopnav run --arm)
    print(f"coopnav demo: {args.scenario}, seed {args.seed}, at {where}; the simulated UGV "
          "is armed and switched to GUIDED (as run --arm)", file=sys.stderr)  # fmt: skip
    app = _open_app(opts, cfg, console)  # binds both ports before the simulator sends
    sim += [
        "--uav", f"udpout:127.0.0.1:{pu}",
        *(a for p in pgs for a in ("--ugv", f"udpout:127.0.0.1:{p}")),
        "--clock", args.clock, "--speed", f"{args.speed:g}",
        "--quiet", "--parent-pid", str(os.getpid()),  # it stops when we do, even by kill -9
    ]  # fmt: skip
    with tempfile.TemporaryFile(mode="w+") as err:
        try:
            child = subprocess.Popen(sim, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=err, start_new_session=True)  # fmt: skip
        except OSError as exc:
            app.close()
            raise UserError(f"cannot start the simulator: {exc.strerror}") from None
        app.child = child
        try:
            code = _run(app, "coopnav demo")
        finally:
            sim_code = _stop_child(child, finished=app.asm.finished)
        err.seek(0)
        lines = [ln for ln in err.read().splitlines() if ln.strip()]
    if sim_code not in (0, -signal.SIGTERM) and code in (0, None):
        why = lines[-1] if lines else f"exit status {sim_code}"
        print(f"coopnav demo: the simulator failed: {why}", file=sys.stderr)
        return 2 if sim_code == 2 else EXIT_RUNTIME
    if code is None:
        return EXIT_RUNTIME
    _report(app, "coopnav demo")
    return code


def _stop_child(proc: subprocess.Popen, finished: bool) -> int:
    """Let the simulator end by itself when it has finished, else SIGTERM, else KILL."""
    for sig in (
        (None, signal.SIGTERM, signal.SIGKILL) if finished else (signal.SIGTERM, signal.SIGKILL)
    ):
        if sig is not None and proc.poll() is None:
            proc.send_signal(sig)
        try:
            return proc.wait(timeout=CHILD_EXIT_GRACE_S if sig is None else 10.0)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()
