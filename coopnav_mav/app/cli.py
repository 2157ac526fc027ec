"""``coopnav run`` and ``coopnav demo``: the companion application's command lines.

* ``coopnav run --uav URL --ugv URL [...]`` runs the companion against two vehicles (the
  simulator, or real ones: the same code);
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
# driving to where its range helps most (feasible).  Seed 3 of the first ten shows the
# point best: three satellites above the wall (no GNSS-only fix, PDOP inf), and over four
# minutes the error falls from 33 to 19 m and the sigma from 27 to 7 m (3D RMS 30 m;
# the UGV parked, ends at 29 m and 14 m, 3D RMS 47 m); at 4x in about 60 s.
DEMO_SCENARIO = "building"
DEMO_SEED = 3
DEMO_DURATION_S = 240.0
DEMO_SPEED = 4.0
DEMO_CLOCK = "realtime"
CHILD_EXIT_GRACE_S = 5.0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ugv-role", choices=UGV_ROLES, default=None,
                   help="planned: the planner steers the UGV; parked: a ranging anchor, never "
                        "commanded; absent: no UGV, no range (default: the config file's, "
                        "else planned)")  # fmt: skip
    p.add_argument("--strategy", choices=PLANNER_STRATEGIES, default=None,
                   help="how the planner moves the UGV (default: the config file's, else "
                        "feasible)")  # fmt: skip
    p.add_argument("--differential", choices=DIFFERENTIAL_MODES, default=None,
                   help="auto: double differences with the UGV's raw GNSS whenever it "
                        "arrives, integer ambiguities fixed with the range; off: the UAV's "
                        "receiver alone (default: the config file's, else off)")  # fmt: skip
    p.add_argument("--summary-json", metavar="FILE", help="write the run's summary here")
    p.add_argument("--headless", action="store_true", help="no dashboard (also when not a TTY)")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="seconds of flight to run, from the first GNSS epoch")  # fmt: skip
    p.add_argument("--tlog", metavar="FILE", help="record every frame in and out")


def register(sub) -> None:
    run = sub.add_parser("run", help="the companion against a UAV and a UGV (MAVLink)",
                         description="Run the companion computer: UWB-augmented GNSS/INS for "
                         "the UAV, guided waypoints for the UGV.", strict=True)  # fmt: skip
    run.add_argument("--uav", required=True, metavar="URL", help="UAV link (udpin:HOST:PORT...)")
    run.add_argument("--ugv", required=True, metavar="URL", help="UGV link (udpin:HOST:PORT...)")
    run.add_argument("--ugv-backend", choices=UGV_BACKENDS, default="pymavlink")
    run.add_argument("--arm", action="store_true",
                     help="switch the UGV to GUIDED and arm it (default: wait for the operator "
                     "to; the UGV is steered only while GUIDED and armed)")  # fmt: skip
    run.add_argument("--signing-key", metavar="HEX|FILE", help="MAVLink 2 signing key")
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
                     f"{SYSTEM_CONFIG} if it exists)")  # fmt: skip
    run.add_argument("--wait", type=positive_float, metavar="S",
                     help="give up (exit status 1) when no vehicle is heard within S seconds "
                     "(default: wait for ever)")  # fmt: skip
    _common(run)
    run.set_defaults(func=run_command)

    demo = sub.add_parser("demo", help="the companion against the simulator, with the dashboard",
                          description="Start coopnav-sim and the companion against it over "
                          "UDP on 127.0.0.1.", strict=True)  # fmt: skip
    demo.add_argument("--scenario", default=DEMO_SCENARIO, help=f"default {DEMO_SCENARIO}")
    demo.add_argument("--constellation", default=None, help="gps | gnss (default: the scenario's)")
    demo.add_argument("--seed", type=int, default=DEMO_SEED, help=f"default {DEMO_SEED}")
    demo.add_argument("--clock", choices=SIM_CLOCKS, default=DEMO_CLOCK)
    demo.add_argument("--speed", type=positive_float, default=DEMO_SPEED, metavar="X",
                      help=f"realtime factor (default {DEMO_SPEED:g})")  # fmt: skip
    _common(demo)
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


def _companion_config(path: str | None, args):
    from coopnav_mav.app.config import companion_config
    from coopnav_mav.tomlconfig import ConfigError

    try:
        return companion_config(path, args.strategy, ugv_role=args.ugv_role,
                                differential=args.differential)  # fmt: skip
    except ConfigError as exc:
        raise UserError(str(exc)) from None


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


def _run(app, prog: str) -> int:
    with _signals(app):
        try:
            code = app.run()
        except Exception as exc:  # not a user mistake: one line that says what
            print(f"{prog}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return EXIT_RUNTIME
    _report(app, prog)
    return EXIT_SIGINT if app.stopped_by == "SIGINT" else code


def _listening(prog: str, opts, config: str | None) -> None:
    """The service's first line: where it listens (or sends), and its configuration."""

    def where(url: str) -> str:
        kind = url.split(":", 1)[0]
        return ("listening on " if kind in ("udpin", "udp", "tcpin") else "") + url

    print(f"{prog}: UAV link {where(opts.uav_url)}, UGV link {where(opts.ugv_url)}; "
          f"config {config or 'defaults'}", file=sys.stderr, flush=True)  # fmt: skip


def _report(app, prog: str) -> None:
    s = app.summary or {}
    rms = s.get("rms_3d_m")
    pg, pa = s.get("pdop_gnss_median"), s.get("pdop_aug_median")

    def f(x, spec=".2f"):
        return "n/a" if x is None else format(x, spec)

    # waypoints are confirmed by the target the UGV reports (Rover acks no
    # SET_POSITION_TARGET), COMMAND_ACKs answer only mode and arming commands
    sup = getattr(app, "sup", None)
    confirmed = sup.counters["target_confirmed"] if sup is not None else 0

    print(
        f"{prog}: {app.end_reason or app.status}; {app.epochs} epochs, strategy {s.get('strategy')}, "
        f"3D RMS {f(rms)} m, median PDOP {f(pg)} GNSS / {f(pa)} with UWB, "
        f"UGV path {f(s.get('ugv_path_m'), '.1f')} m, {s.get('waypoints_sent', 0)} waypoints "
        f"({confirmed} confirmed by the UGV's target report), {s.get('acks', 0)} command acks",
        file=sys.stderr,
    )


# ------------------------------------------------------------------------- commands
def _options(args, uav: str, ugv: str, **kw):
    from coopnav_mav.app.runner import AppOptions
    from coopnav_mav.link.transports import LinkError, parse_url

    for url in (uav, ugv):
        try:
            parse_url(url)
        except LinkError as exc:
            raise UserError(str(exc)) from None
    check_writable(args.summary_json)
    check_writable(args.tlog)
    return AppOptions(uav_url=uav, ugv_url=ugv, tlog=args.tlog, summary_json=args.summary_json,
                      duration_s=args.duration, **kw)  # fmt: skip


def _outputs(names: list[str]) -> tuple[str, ...]:
    from coopnav_mav.app.outputs import parse_outputs

    try:
        return parse_outputs(names)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def run_command(args) -> int:
    key = _key(args.signing_key)
    path = config_path(args.config)
    cfg = _companion_config(path, args)
    console = _console(args.headless)
    opts = _options(
        args, args.uav, args.ugv, ugv_backend=args.ugv_backend, signing_key=key,
        outputs=_outputs(args.output + ["gps-input"] * args.inject_gps_input),
        output_hz=args.output_rate, arm=args.arm, wait_s=args.wait, progress=console is None,
    )  # fmt: skip
    app = _open_app(opts, cfg, console)
    _listening("coopnav run", opts, path)
    return _run(app, "coopnav run")


def demo_command(args) -> int:
    cfg = _companion_config(None, args)
    duration = args.duration if args.duration is not None else DEMO_DURATION_S
    console = _console(args.headless)
    from coopnav_mav.link.transports import free_udp_port

    pu, pg = free_udp_port(), free_udp_port()
    args.duration = None  # the simulator ends the run (FINISHED)
    # the demo is the UGV's operator: its Rover boots in HOLD, disarmed, and the demo
    # switches it to GUIDED and arms it (coopnav run --arm)
    print("coopnav demo: arming the simulated UGV and switching it to GUIDED (as run --arm)",
          file=sys.stderr)  # fmt: skip
    opts = _options(args, f"udpin:127.0.0.1:{pu}", f"udpin:127.0.0.1:{pg}",
                    progress=console is None, arm=True)  # fmt: skip
    app = _open_app(opts, cfg, console)  # binds both ports before the simulator sends
    argv = [
        sys.executable, "-m", "sitl_sim", "--uav", f"udpout:127.0.0.1:{pu}",
        "--ugv", f"udpout:127.0.0.1:{pg}", "--scenario", args.scenario, "--seed", str(args.seed),
        "--duration", f"{duration:g}", "--clock", args.clock, "--speed", f"{args.speed:g}",
        "--quiet", "--parent-pid", str(os.getpid()),  # it stops when we do, even by kill -9
    ]  # fmt: skip
    if args.constellation is not None:
        argv += ["--constellation", args.constellation]
    with tempfile.TemporaryFile(mode="w+") as err:
        try:
            child = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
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
    if sim_code not in (0, -signal.SIGTERM) and code == 0:
        why = lines[-1] if lines else f"exit status {sim_code}"
        print(f"coopnav demo: the simulator failed: {why}", file=sys.stderr)
        return 2 if sim_code == 2 else EXIT_RUNTIME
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
