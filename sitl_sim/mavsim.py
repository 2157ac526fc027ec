"""``coopnav-sim --uav URL --ugv URL [...]``: the simulated world served as two MAVLink systems.

One process steps :class:`sitl_sim.world.World` and speaks MAVLink 2 as the UAV (system 1,
:mod:`sitl_sim.endpoints.uav`) on one link and the UGV (system 2, an ArduPilot-Rover-like
vehicle, :mod:`sitl_sim.endpoints.ugv`) on the other.  URLs are mavutil connection strings
(``udpin:127.0.0.1:14550``, ``udpout:127.0.0.1:14540``, ``tcp:...``, ``tcpin:...``, serial).

Clocks:

* ``--clock realtime`` paces ticks by the wall clock, ``--speed X`` times faster.  A thread
  (:class:`AheadStepper`) computes the world a few ticks ahead and the main thread sends
  each tick at its deadline (HIL_SENSOR first), so a GNSS epoch's several milliseconds of
  computation never delay the 100 Hz IMU stream.  Commands received meanwhile are queued
  and applied before the next step (:class:`WorldView`); the world applies them at its
  next GNSS epoch anyway.
* ``--clock lockstep`` runs as fast as the CPU allows but steps past GNSS epoch ``k`` only
  after the companion answered it (docs/protocol.md; :mod:`sitl_sim.lockstep`).  It
  first waits for the companion to appear on both links.  No answer within
  ``--lockstep-timeout`` -> one line on stderr, exit status 3.

``--rinex DIR`` writes both receivers' observations, the navigation file and the truth
while the run goes (:mod:`sitl_sim.rinex`), the same files ``coopnav-sim generate
--rinex`` writes for the same scenario and seed when nothing commands the UGV.

Exit status: 0 done or stopped by SIGINT/SIGTERM (the tlog is flushed and closed), 2 bad
input (one line on stderr), 3 lockstep timeout, 1 an unexpected runtime error.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import signal
import sys
import threading
import time
from collections import deque
from pathlib import Path

from coopnav_mav.cliutil import OneLineParser, UserError
from coopnav_mav.core.enums import SIM_CLOCKS

EXIT_OK = 0
EXIT_RUNTIME = 1
EXIT_USAGE = 2
HEARTBEAT_PERIOD_S = 1.0
ANNOUNCE_PERIOD_S = 30.0  # the scenario's STATUSTEXT: at start, then this often (wall time)
STATUSTEXT_MAX = 50  # MAVLink's STATUSTEXT text field
SEVERITY_INFO = 6  # MAV_SEVERITY_INFO
MASK_KEYS = ("site.", "site__", "uav.", "uav__")  # --set keys that change the sky's mask
MAX_LAG_S = 0.5  # realtime: further behind than this, re-anchor the clock instead of bursting
WAIT_SLICE_S = 0.2  # longest blocking wait, so SIGINT/SIGTERM are seen promptly
LOOKAHEAD_TICKS = 5  # realtime: how far the world is computed ahead of the wall clock
GIL_SWITCH_INTERVAL_S = 2e-4
YIELD_AFTER_IMU_S = 3e-4


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="coopnav-sim",
        usage="coopnav-sim [-h] --uav URL --ugv URL [options]\n"
        "       coopnav-sim generate [-h] [options]   (a data set, no network: generate --help)",
        description="Serve the simulated UAV (system 1) and UGV (system 2) over MAVLink 2. "
        "To write a data set without any network instead: coopnav-sim generate --help.",
    )
    p.add_argument("--uav", required=True, metavar="URL", help="UAV link (mavutil string)")
    p.add_argument("--ugv", required=True, action="append", metavar="URL",
                   help="UGV link (mavutil string); twice for a scenario with two UGVs (the "
                        "second is MAVLink system 3)")  # fmt: skip
    p.add_argument("--scenario", default="urban-canyon", metavar="NAME|FILE.toml",
                   help="a preset (urban-canyon, building, open-sky, building-two-ugvs...) or "
                   "a scenario file (default urban-canyon)")  # fmt: skip
    p.add_argument("--constellation", default=None,
                   help="replace the scenario's: gps, gnss or system letters (G,E)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="draws the place, the time and every error (default 0)")  # fmt: skip
    p.add_argument("--map", default=None, metavar="FILE.geojson",
                   help="the site's buildings (UWB's NLOS, the UGV's obstacles with "
                        "ugv.geofence_buildings, the sky with site.mask = map; default: the "
                        "scenario's)")  # fmt: skip
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds to run (default: the scenario's duration_s)")  # fmt: skip
    p.add_argument("--clock", choices=SIM_CLOCKS, default="realtime",
                   help="realtime: paced by --speed; lockstep: each GNSS epoch waits for the "
                   "companion's answer, as fast as the CPU allows (default realtime)")  # fmt: skip
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="times real time, with --clock realtime (default 1)")  # fmt: skip
    p.add_argument("--signing-key", default=None, metavar="HEX|FILE",
                   help="sign what it sends and take only signed commands: 64 hex digits or a "
                   "file holding them (default: no signing)")  # fmt: skip
    p.add_argument("--tlog", default=None, metavar="FILE", help="record every frame in and out")
    p.add_argument("--lockstep-timeout", type=float, default=None, metavar="S",
                   help="lockstep: exit (status 3) when an epoch's answer takes longer "
                   "(default 10)")  # fmt: skip
    p.add_argument("--startup-timeout", type=float, default=None, metavar="S",
                   help="exit (status 3) when no companion is heard on both links within S "
                   "seconds (default 30)")  # fmt: skip
    p.add_argument("--stats", default=None, metavar="FILE", help="write link counters (JSON)")
    p.add_argument("--rinex", default=None, metavar="DIR",
                   help="write RINEX observations, navigation and truth files here")  # fmt: skip
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="replace one scenario value, e.g. ugv.initial_mode=GUIDED, "
                   "ugv.initial_armed=true (a TOML value; anything else is a string)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no summary line at exit")
    p.add_argument("--check", action="store_true",
                   help="only check the scenario and the options (exit 0, or 2 with one line)")  # fmt: skip
    p.add_argument("--parent-pid", type=int, default=None, metavar="PID",
                   help="stop when process PID ends, however it ends (coopnav demo's)")  # fmt: skip
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
        if args.parent_pid is not None:
            exit_with_parent(args.parent_pid)
        sim = _setup(args)
        if sim is None:  # --check: all is well
            return EXIT_OK
    except SystemExit as exc:  # the parser has printed its one line (or --help)
        return int(exc.code or 0)
    except UserError as exc:
        print(f"coopnav-sim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return sim.run_and_close()


PR_SET_PDEATHSIG = 1
PARENT_POLL_S = 0.5


def exit_with_parent(parent_pid: int) -> None:
    """SIGTERM ourselves (a clean stop: the tlog closed) when ``parent_pid`` ends, even by
    ``kill -9``: Linux's PR_SET_PDEATHSIG (through libc's ``prctl``; it fires when the
    thread that started us ends), and on every system a thread that notices we were
    re-parented (polled every :data:`PARENT_POLL_S`).  Already gone: at once."""
    import ctypes
    import os

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the watch below does it
        pass

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os.kill(os.getpid(), signal.SIGTERM)

    if os.getppid() != parent_pid:
        raise UserError(f"--parent-pid {parent_pid}: that process is not our parent (gone?)")
    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _positive(name: str, value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UserError(f"{name} must be a positive number, got {value}")


def _setting(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` of ``--set``: the value read as TOML (``true``, ``1.5``, ``[1, 2]``,
    ``"text"``), else the text itself."""
    import tomllib

    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise UserError(f"--set {text!r}: expected KEY=VALUE, e.g. ugv.initial_mode=GUIDED")
    try:
        return key.strip(), tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return key.strip(), value.strip()


def _setup(args) -> Simulation | None:
    from coopnav_mav.link.signing import SigningKeyError, parse_key
    from coopnav_mav.link.transports import LinkError, parse_url
    from sitl_sim.lockstep import DEFAULT_TIMEOUT_S, STARTUP_TIMEOUT_S

    for name in ("speed", "duration", "lockstep_timeout", "startup_timeout"):
        _positive("--" + name.replace("_", "-"), getattr(args, name))
    try:
        parse_url(args.uav)
        for url in args.ugv:
            parse_url(url)
        if len(args.ugv) > 2:
            raise UserError("--ugv: at most two UGV links")
    except LinkError as exc:
        raise UserError(str(exc)) from None
    key = None
    if args.signing_key is not None:
        try:
            key = parse_key(args.signing_key)
        except SigningKeyError as exc:
            raise UserError(str(exc)) from None
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import World

    overrides = {} if args.duration is None else {"duration_s": float(args.duration)}
    if args.constellation is not None:
        overrides["constellation"] = args.constellation
    if args.map is not None:
        overrides["map.file"] = str(Path(args.map).resolve())
    overrides |= dict(_setting(s) for s in args.set)
    try:
        scenario = load_scenario(args.scenario, seed=args.seed, **overrides)
        if args.check:
            return None
        world = World(scenario, args.seed)
    except ValueError as exc:  # ScenarioError is a ValueError
        raise UserError(str(exc).splitlines()[0]) from None
    rinex = None
    if args.rinex is not None:
        from sitl_sim.rinex import RinexRecorder
        from sitl_sim.rinex.record import prepare_dir

        try:
            path = prepare_dir(args.rinex)
            t_end = world.t_start_gps_s + scenario.duration_s
            rinex = RinexRecorder(path, scenario, world.sky, t_end)
        except OSError as exc:
            raise UserError(str(exc)) from None
    return Simulation(
        world,
        args.uav,
        args.ugv[0],
        ugv2_url=args.ugv[1] if len(args.ugv) > 1 else None,
        announce=scenario_note(args.scenario, args.seed, overrides),
        clock=args.clock,
        speed=args.speed,
        signing_key=key,
        tlog_path=args.tlog,
        lockstep_timeout_s=args.lockstep_timeout or DEFAULT_TIMEOUT_S,
        startup_timeout_s=args.startup_timeout or STARTUP_TIMEOUT_S,
        stats_path=args.stats,
        quiet=args.quiet,
        rinex=rinex,
    )


def scenario_note(scenario: str, seed: int, overrides: dict) -> str | None:
    """The STATUSTEXT that names the scenario on the UAV link (a log's reader draws its sky
    mask from it: ``coopnav replay``), or None when it cannot say it truly in 50
    characters or an override changed the mask."""
    text = f"coopnav-sim: scenario {scenario} seed {seed}"
    if len(text) > STATUSTEXT_MAX or any(k.startswith(MASK_KEYS) for k in overrides):
        return None
    return text


class WorldView:
    """What the endpoints see of the world.  Reads go to the world; in realtime mode the
    world is stepped ahead in a thread, so its writes (``command``, ``set_ugv_mode``) are
    queued and applied by that thread before its next step.  Meanwhile the UGV reads back
    the mode and arming it was last given (so "arm" then "reposition" works at once, as on
    a Rover), and ``t_gps_s`` is the time of the last tick sent rather than the one being
    computed."""

    def __init__(self, world):
        self._world = world
        self.pending: deque | None = None  # None: apply at once (lockstep, single thread)
        self.lock = threading.Lock()
        self.mode_given: dict[str, tuple[str, bool]] = {}  # per UGV, not applied yet
        self.t_sent_gps_s = float(world.t_gps_s)
        self._ugvs = {name: _UgvView(self, name) for name in world.ugvs}

    def __getattr__(self, name):
        return getattr(self._world, name)

    @property
    def t_gps_s(self) -> float:
        return self.t_sent_gps_s if self.pending is not None else self._world.t_gps_s

    @property
    def ugv(self):
        return self.ugvs["ugv"]

    @property
    def ugvs(self):
        return self._ugvs if self.pending is not None else self._world.ugvs

    def command(self, cmd) -> None:
        if self.pending is None:
            self._world.command(cmd)
            return
        with self.lock:
            self.pending.append((self._world.command, (cmd,)))

    def set_ugv_mode(self, mode: str, armed: bool, vehicle: str = "ugv") -> None:
        if self.pending is None:
            self._world.set_ugv_mode(mode, armed, vehicle)
            return
        with self.lock:
            self.pending.append((self._world.set_ugv_mode, (mode, armed, vehicle)))
            self.mode_given[vehicle] = (mode, bool(armed))

    def apply_pending(self) -> None:
        """(Stepper thread) apply the queued writes, in order."""
        with self.lock:
            while self.pending:
                fn, args = self.pending.popleft()
                fn(*args)
            self.mode_given.clear()


class _UgvView:
    """One of the world's UGVs with the mode/arming given but not applied yet."""

    def __init__(self, view: WorldView, name: str):
        self._view = view
        self._name = name

    def __getattr__(self, name):
        return getattr(self._view._world.ugvs[self._name], name)

    @property
    def mode(self) -> str:
        given = self._view.mode_given.get(self._name)
        return given[0] if given is not None else self._view._world.ugvs[self._name].mode

    @property
    def armed(self) -> bool:
        given = self._view.mode_given.get(self._name)
        return given[1] if given is not None else self._view._world.ugvs[self._name].armed


class AheadStepper(threading.Thread):
    """Steps the world up to ``lookahead`` ticks ahead of the wall clock in a thread, so the
    sender never waits for a GNSS epoch's computation (the world's commands take effect at
    its next epoch anyway).  The GIL switch interval is shortened so that the sender gets
    the interpreter back within a fraction of a millisecond."""

    def __init__(self, world, view: WorldView, lookahead: int = LOOKAHEAD_TICKS):
        super().__init__(name="world-ahead", daemon=True)
        self.world = world
        self.view = view
        view.pending = deque()
        self.queue: queue.Queue = queue.Queue(maxsize=lookahead)
        self.stop = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        w = self.world
        try:
            while not self.stop.is_set() and w.tick < w.n_ticks:
                self.view.apply_pending()
                item = (w.step(), w.t_gps_s, w.tick)
                while not self.stop.is_set():
                    try:
                        self.queue.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
        except BaseException as exc:  # handed to the sender, which reports it
            self.error = exc
        finally:
            while not self.stop.is_set():
                try:
                    self.queue.put(None, timeout=0.1)
                    break
                except queue.Full:
                    continue

    def next(self):
        """``(events, t_gps_s, tick)`` of the next tick, or None at the end."""
        while True:
            try:
                item = self.queue.get(timeout=1.0)
                break
            except queue.Empty:
                if not self.is_alive():
                    item = None
                    break
        if item is None and self.error is not None:
            raise self.error
        return item


class Simulation:
    """The world, its two endpoints and the clock (module docstring)."""

    def __init__(
        self,
        world,
        uav_url: str,
        ugv_url: str,
        *,
        ugv2_url: str | None = None,
        clock: str = "realtime",
        speed: float = 1.0,
        signing_key: bytes | None = None,
        tlog_path: str | None = None,
        lockstep_timeout_s: float = 10.0,
        startup_timeout_s: float = 30.0,
        stats_path: str | None = None,
        quiet: bool = False,
        rinex=None,
        announce: str | None = None,
    ):
        from coopnav_mav.link.codec import Codec
        from coopnav_mav.link.tlog import TlogWriter
        from coopnav_mav.link.transports import Link, LinkError
        from sitl_sim.endpoints import UavEndpoint, UgvEndpoint
        from sitl_sim.lockstep import EpochGate

        self.world = world
        self.clock = clock
        self.speed = float(speed)
        self.lockstep_timeout_s = float(lockstep_timeout_s)
        self.startup_timeout_s = float(startup_timeout_s)
        self.stats_path = stats_path
        self.quiet = quiet
        self.rinex = rinex  # a RinexRecorder (sitl_sim.rinex), closed with the simulation
        self.announce = announce  # the scenario's STATUSTEXT (scenario_note)
        self._next_announce = -math.inf
        self.stop_requested = False
        names = tuple(world.ugvs)
        urls = (ugv_url,) + ((ugv2_url,) if ugv2_url is not None else ())
        if len(urls) != len(names):
            raise UserError(
                f"the scenario has {len(names)} UGV(s): give --ugv {'once' if len(names) == 1 else 'twice'}"
            )
        self.gate = EpochGate(names)
        self.epochs = 0
        self.overruns = 0
        self.tlog = None
        self.links = []
        try:
            if tlog_path is not None:
                try:
                    self.tlog = TlogWriter(tlog_path)
                except OSError as exc:
                    raise UserError(f"cannot write tlog {tlog_path}: {exc.strerror}") from None
            imu_dt = 1.0 / world.scenario.imu_hz
            for url, sysid in ((uav_url, 1), *((u, 2 + i) for i, u in enumerate(urls))):
                codec = Codec(imu_dt_s=imu_dt)
                try:  # lockstep: several frames to a datagram (flushed before each wait)
                    lk = Link(url, sysid=sysid, compid=1, codec=codec, signing_key=signing_key,
                              tlog=self.tlog, coalesce=clock == "lockstep")  # fmt: skip
                except LinkError as exc:
                    raise UserError(str(exc)) from None
                self.links.append(lk)
        except BaseException:
            self.close()
            raise
        self.uav_link = self.links[0]
        self.ugv_links = self.links[1:]
        self.ugv_link = self.ugv_links[0]
        for u in world.ugvs.values():
            u.boot()  # the Rover's boot state (HOLD, disarmed unless the scenario says)
        self.view = WorldView(world)
        self.uav = UavEndpoint(self.uav_link, self.view, self.gate)
        self.ugv_eps = [UgvEndpoint(lk, self.view, self.gate, name)
                        for lk, name in zip(self.ugv_links, names, strict=True)]  # fmt: skip
        self.ugv = self.ugv_eps[0]
        self.endpoints = (self.uav, *self.ugv_eps)
        self._endpoint_of = dict(zip(self.links, self.endpoints, strict=True))

    # ------------------------------------------------------------------ lifecycle
    def run_and_close(self) -> int:
        from sitl_sim.lockstep import EXIT_LOCKSTEP_TIMEOUT, LockstepTimeout

        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in old:
            signal.signal(s, self._on_signal)
        code = EXIT_OK
        try:
            self.run()
        except LockstepTimeout as exc:
            print(f"coopnav-sim: {exc}", file=sys.stderr)
            code = EXIT_LOCKSTEP_TIMEOUT
        except Exception as exc:  # not a user mistake: keep it to one line, but say what
            print(f"coopnav-sim: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
            code = EXIT_RUNTIME
        finally:
            self.close()
            for s, h in old.items():
                signal.signal(s, h)
        return code

    def _on_signal(self, signum, _frame) -> None:
        self.stop_requested = True

    def close(self) -> None:
        if self.rinex is not None:
            self.rinex.close()
        for lk in self.links:
            lk.close()
        if self.tlog is not None:
            self.tlog.close()
        if self.stats_path is not None:
            self._write_stats()
        if not self.quiet and hasattr(self, "uav_link"):
            print(f"coopnav-sim: {self.summary()}", file=sys.stderr)

    def counters(self) -> dict[str, dict[str, int]]:
        out = {"uav": dict(self.uav_link.counters)}
        for ep in self.ugv_eps:
            out[ep.vehicle] = dict(ep.link.counters)
        return out

    def summary(self) -> str:
        w = self.world
        dropped = {}
        for name, c in self.counters().items():
            d = {k: v for k, v in c.items() if not k.startswith(("tx_", "rx_"))}
            dropped[name] = sum(d.values())
        return (
            f"stopped at t_rel={w.tick / w.scenario.imu_hz:.2f} s after {self.epochs} epochs; "
            f"rejected frames uav={dropped.get('uav', 0)} ugv={dropped.get('ugv', 0)}"
        )

    def _write_stats(self) -> None:
        w = self.world
        data = {
            "ticks": w.tick,
            "epochs": self.epochs,
            "t_gps_s": w.t_gps_s,
            "overruns": self.overruns,
            **{name: {"mode": u.mode, "armed": bool(u.armed),
                      "pos_enu_m": [float(v) for v in u.pos_enu_m]}
               for name, u in w.ugvs.items()},
            "links": self.counters() if hasattr(self, "uav_link") else {},
            "uav": {"timesync": self.uav.timesync, "origin": self.uav.origin}
            if hasattr(self, "uav") else {},
        }  # fmt: skip
        try:
            Path(self.stats_path).write_text(json.dumps(data, indent=1, sort_keys=True))
        except OSError as exc:
            print(f"coopnav-sim: cannot write stats {self.stats_path}: {exc}", file=sys.stderr)

    # ------------------------------------------------------------------ the loop
    def _service(self, links=None) -> None:
        for lk in links if links is not None else self.links:
            self._endpoint_of[lk].service()

    def _wait_service(self, timeout_s: float) -> None:
        from coopnav_mav.link.transports import wait_any

        ready = wait_any(self.links, max(0.0, min(timeout_s, WAIT_SLICE_S)))
        if ready:
            self._service(ready)
            self._flush()  # our answers (COMMAND_ACKs ...) go while we wait

    def _heartbeats(self, t_gps_s: float) -> None:
        for ep in self.endpoints:
            ep.send_heartbeat()
            ep.send_system_time(t_gps_s)
        now = time.monotonic()
        if self.announce is not None and now >= self._next_announce:
            self.uav.statustext(self.announce, severity=SEVERITY_INFO)
            self._next_announce = now + ANNOUNCE_PERIOD_S

    def run(self) -> None:
        from coopnav_mav.cliutil import settled_heap

        with settled_heap():
            self._run()

    def _run(self) -> None:
        from coopnav_mav.core.types import SimStatus

        w = self.world
        lockstep = self.clock == "lockstep"
        if lockstep:
            self._startup()
        t0 = w.t_gps_s
        self._heartbeats(t0)
        next_hb = t0 + HEARTBEAT_PERIOD_S
        wall0 = time.monotonic()
        speed = self.speed
        stepper = None
        if not lockstep:
            stepper = AheadStepper(w, self.view)
            sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
            stepper.start()
        try:
            self._loop(stepper, t0, next_hb, wall0, speed)
        finally:
            if stepper is not None:
                stepper.stop.set()
                stepper.join(timeout=5)
        if not self.stop_requested:
            seq = max(self.ugv.epoch_seq, 0)
            fin = SimStatus(w.t_gps_s, seq, self.clock, "finished", self.lockstep_timeout_s)
            for lk in self.links:
                lk.send(fin)
            self._flush()

    def _loop(self, stepper, t0: float, next_hb: float, wall0: float, speed: float) -> None:
        from coopnav_mav.core.types import GnssEpoch, SimStatus

        w = self.world
        lockstep = stepper is None
        unanswered: int | None = None  # lockstep: the last epoch sent, not yet answered
        while not self.stop_requested:
            if lockstep:
                if w.tick >= w.n_ticks:
                    break
                events = w.step_uav()
                t = w.t_gps_s
                if w.tick % w.per == 0:  # at epochs: commands act at epochs only
                    self._service()
            else:
                item = stepper.next()  # computed ahead of its deadline ...
                if item is None:
                    break
                events, t, _tick = item
                deadline = wall0 + (t - t0) / speed
                while not self.stop_requested:
                    now = time.monotonic()
                    if now >= deadline:
                        if now - deadline > MAX_LAG_S:
                            wall0 += now - deadline
                            self.overruns += 1
                        break
                    self._wait_service(deadline - now)
                self.view.t_sent_gps_s = t
            if self.rinex is not None and len(events) > 1:  # an epoch (more than the IMU)
                for e in events:
                    self.rinex.add(e)
            if t >= next_hb - 1e-9:
                self._heartbeats(t)
                next_hb += HEARTBEAT_PERIOD_S
            if not lockstep and len(events) > 1:
                # an epoch: the IMU sample goes first, then the CPU is offered to its receiver
                # before a millisecond or two of encoding the epoch (on a busy 2-core machine
                # the receiver otherwise wakes up only after it)
                self.uav.publish(events[:1])
                time.sleep(YIELD_AFTER_IMU_S)
                self.uav.publish(events[1:])
            else:
                self.uav.publish(events)  # ... and sent at it
            for ep in self.ugv_eps:
                ep.publish(events)
            epoch = next((e for e in events if type(e) is GnssEpoch and e.vehicle == "uav"), None)
            if epoch is not None:
                self.epochs += 1
                if lockstep:
                    # the UAV's ticks and epoch went out without the previous answer (nothing
                    # in them depends on it); the UGV's half takes its commands: it waits
                    if unanswered is not None:
                        self._await(unanswered)
                    ugv = w.step_ugv()
                    self.uav.publish(ugv)  # the ranges
                    for ep in self.ugv_eps:
                        ep.publish(ugv)
                    st = SimStatus(
                        t, epoch.epoch_seq, "lockstep", "waiting", self.lockstep_timeout_s
                    )
                    for lk in self.links:
                        lk.send(st)
                    self._flush()  # the epoch is whole: the companion may answer it
                    unanswered = epoch.epoch_seq
        if unanswered is not None and not self.stop_requested and w.tick >= w.n_ticks:
            self._await(unanswered)

    def _startup(self) -> None:
        from sitl_sim.lockstep import LockstepTimeout

        deadline = time.monotonic() + self.startup_timeout_s
        next_hb = 0.0
        while not self.stop_requested:
            # every link's companion there, and the mission it asked for sent (so that in
            # lockstep the companion has it before the first epoch, as in-process)
            if all(self._peer(lk) for lk in self.links) and not self.uav.mission_sending:
                return
            now = time.monotonic()
            if now >= deadline:
                named = [("UAV", self.uav_link)] + [
                    (e.vehicle.upper(), e.link) for e in self.ugv_eps
                ]
                missing = [n for n, lk in named if not self._peer(lk)]
                if not missing:
                    raise LockstepTimeout(
                        f"lockstep: the companion's mission download did not finish within "
                        f"{self.startup_timeout_s:g} s"
                    )
                raise LockstepTimeout(
                    f"lockstep: no companion on the {' and '.join(missing)} link(s) within "
                    f"{self.startup_timeout_s:g} s"
                )
            if now >= next_hb:
                self._heartbeats(self.world.t_gps_s)
                self._flush()
                next_hb = now + 0.5
            self._wait_service(min(deadline, next_hb) - now)

    @staticmethod
    def _peer(link) -> bool:
        return any(s != link.sysid for s in link.peers)

    def _flush(self) -> None:
        for lk in self.links:
            lk.flush()

    def _await(self, k: int) -> None:
        from sitl_sim.lockstep import LockstepTimeout

        self._flush()
        gate = self.gate
        self._service()
        if gate.answered(k):
            return
        start = time.monotonic()
        deadline = start + self.lockstep_timeout_s
        next_hb = start + HEARTBEAT_PERIOD_S
        while not gate.answered(k):
            if self.stop_requested:
                return
            now = time.monotonic()
            if now >= deadline:
                raise LockstepTimeout(
                    f"lockstep: no {gate.missing(k)} for GNSS epoch {k} within "
                    f"{self.lockstep_timeout_s:g} s (did the companion stop?)"
                )
            if now >= next_hb:  # keep GCS links alive while we wait
                for ep in self.endpoints:
                    ep.send_heartbeat()
                self._flush()
                next_hb = now + HEARTBEAT_PERIOD_S
            self._wait_service(min(deadline, next_hb) - now)


__all__ = ["Simulation", "main"]
