"""The companion application's loop: two MAVLink links in, ``Companion.step`` in the middle,
the solution, the planner status and the UGV's commands out.

Threads: this loop (the main thread under ``coopnav run``: it reads both links, feeds the
companion, answers the lockstep handshake and commands the UGV), the dashboard's render
thread (:class:`~coopnav_mav.ui.live.LiveDashboard`: it only reads the latest view), the
tlog's flush thread, and with ``--ugv-backend mavsdk`` MAVSDK's own threads (they only
queue bytes; the loop sends them).  Nothing here blocks longer than :data:`WAIT_S`.

One pass of the loop:

1. HEARTBEATs as an onboard computer (component 191) on both links, at 1 Hz;
2. every frame available on both links is decoded (``link.codec``); the core's events and
   COOPNAV_SIM_STATUS go to the :class:`~coopnav_mav.core.feed.CompanionFeed` (the epoch
   assembler, ``Companion.step`` and the record: the input path the replay runs too), the
   UGV's HEARTBEAT / COMMAND_ACK / STATUSTEXT / POSITION_TARGET_GLOBAL_INT to the
   :class:`~coopnav_mav.app.ugvctl.UgvSupervisor`;
3. what its assembler releases is fed to ``Companion.step`` in order, and each epoch's
   end (lockstep: WAITING on both links; realtime: both links past it, or a deadline)
   gives the epoch's outputs: COOPNAV_NAV_SOLUTION and COOPNAV_PLANNER_STATUS on the UAV
   link, the waypoint on the UGV link and, in lockstep, COOPNAV_EPOCH_ACK after it; the
   autopilot's fused outputs (``outputs``: ODOMETRY, GPS_INPUT, GLOBAL_POSITION_SENSOR) go
   at their own rate as the UAV's IMU samples pass their instants
   (:class:`~coopnav_mav.app.outputs.NavOutputs`);
4. the supervisor's retries and mode keeping; the links' health: a UAV link silent for
   :data:`UAV_LOST_S` makes the solution stale -- the app coasts on its last solution
   (published once a second, DEGRADED, its covariance growing), stops the UGV and sends
   no autopilot output until the UAV is back; a silent UGV link is reported (the UGV holds on
   its own failsafe, and the supervisor restores GUIDED when it is back).

It ends on ``duration_s`` (of the vehicles' time, from the first epoch), when no vehicle
has been heard within ``wait_s`` (exit status 1), on :meth:`CompanionApp.stop` (a signal),
or when the simulator says FINISHED; :attr:`CompanionApp.end_reason` says which.  Closing
writes the summary (``run_summary``) and closes the tlog.  Headless with ``progress``, a
line on stderr every :data:`PROGRESS_PERIOD_S` of wall time, waiting or flying.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from coopnav_mav.app.outputs import DEFAULT_RATE_HZ, NavOutputs
from coopnav_mav.app.ugvctl import UgvSupervisor
from coopnav_mav.app.viewmodel import ViewBuilder
from coopnav_mav.cliutil import settled_heap, write_json
from coopnav_mav.core.companion import CompanionConfig, EpochEnd
from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.epochs import EVENT_TYPES, Release
from coopnav_mav.core.feed import CompanionFeed
from coopnav_mav.core.runrecord import RunCounters, keepout_radius_m, run_summary
from coopnav_mav.core.types import (
    ImuSample,
    NavSolution,
    PlannerStatus,
    SimStatus,
    StandaloneFix,
    UgvGoto,
    UgvHold,
    VehicleState,
)
from coopnav_mav.link.codec import VEHICLE_OF_SYSID, Codec, rejections
from coopnav_mav.link.messages import COMPANION_COMPID, COMPANION_SYSID, EpochAck
from coopnav_mav.link.mission import MissionDownload
from coopnav_mav.link.navmsgs import usable
from coopnav_mav.link.tlog import TlogWriter
from coopnav_mav.link.transports import Link, wait_any
from coopnav_mav.ui.view import LinkView

HEARTBEAT_PERIOD_S = 1.0
WAIT_S = 0.02
UAV_LOST_S = 2.0
UGV_LOST_S = 2.0
COAST_PERIOD_S = 1.0
COAST_SIGMA_MPS = 1.0
"""While coasting, the position's 1-sigma grows by this much per second (each axis)."""
ACK_WAIT_S = 3.0  # lockstep with MAVSDK: the ack goes at the latest this long after
PLACEHOLDER_SIGMA_M = 1000.0
RATE_WINDOW_S = 3.0  # the links' message rates: over the last few seconds
RATE_SAMPLE_S = 0.1
PROGRESS_PERIOD_S = 30.0  # headless progress lines: one every this many seconds
EXIT_NO_VEHICLE = 1


@dataclass(frozen=True, slots=True)
class AppOptions:
    """What ``coopnav run`` was asked to do (the CLI's flags, checked)."""

    uav_url: str
    ugv_url: str
    ugv2_url: str | None = None  # a second UGV (MAVLink system 3), planned with the first
    ugv_backend: str = "pymavlink"
    tlog: str | None = None
    signing_key: bytes | None = None
    outputs: tuple[str, ...] = ()  # for the UAV's autopilot (app.outputs.parse_outputs)
    output_hz: float = DEFAULT_RATE_HZ
    arm: bool = False  # request GUIDED and arming (default: wait for the operator)
    summary_json: str | None = None
    duration_s: float | None = None
    progress: bool = False  # headless: a line of progress every PROGRESS_PERIOD_S
    wait_s: float | None = None  # no UAV heard within this: end, exit status 1
    export_dir: str | None = None  # at the end, the run for other viewers (coopnav_mav.export)
    site: str = ""  # where the vehicles are, when the app knows it (the demo's place)

    @property
    def ugv_urls(self) -> dict[str, str]:
        """The UGV links by vehicle name (``ugv``, ``ugv2``)."""
        return {"ugv": self.ugv_url, **({"ugv2": self.ugv2_url} if self.ugv2_url else {})}


class LinkStats:
    """One link's receive statistics for the dashboard: rate, last seen, sequence gaps."""

    def __init__(self, name: str, link: Link):
        self.name = name
        self.link = link
        self.frames = 0
        self.last_s = -math.inf
        self.lost = 0
        self._seq: dict[tuple[int, int], int] = {}
        self._samples: deque[tuple[float, int]] = deque()  # (time, frames) for the rate

    def note(self, frames, now_s: float) -> None:
        seqs = self._seq
        for fr in frames:
            key = (fr.sysid, fr.compid)
            last = seqs.get(key)
            if last is not None:
                gap = (fr.seq - last - 1) & 0xFF
                if 0 < gap < 128:  # a duplicate or a reorder looks like a huge gap
                    self.lost += gap
            seqs[key] = fr.seq
        self.frames += len(frames)
        self.last_s = now_s
        smp = self._samples
        if not smp or now_s - smp[-1][0] >= RATE_SAMPLE_S:
            smp.append((now_s, self.frames))
            while now_s - smp[0][0] > RATE_WINDOW_S:
                smp.popleft()

    def view(self, now_s: float) -> LinkView:
        rate = math.nan
        if self._samples and now_s - self._samples[0][0] > RATE_SAMPLE_S:
            t0, n0 = self._samples[0]
            rate = (self.frames - n0) / (now_s - t0)
        bad = sum(rejections(self.link.counters).values())
        age = now_s - self.last_s if math.isfinite(self.last_s) else math.nan
        return LinkView(self.name, rate_hz=rate, last_seen_age_s=age, bad=bad, lost=self.lost)


class CompanionApp:
    """The app (module docstring).  ``companion_config``: the companion's settings;
    ``console``: a rich Console to draw the dashboard on (None: headless);
    ``clock``: the wall clock (``time.monotonic``); ``record_latency``: keep each epoch's
    time from the arrival of its last datagram (the kernel's receive time stamp) to its
    waypoint's send in :attr:`latencies_s`; ``keep_outputs``: keep every
    output of the companion in :attr:`outputs` (tests)."""

    def __init__(
        self,
        options: AppOptions,
        companion_config: CompanionConfig,
        *,
        console=None,
        clock: Callable[[], float] = time.monotonic,
        record_latency: bool = False,
        keep_outputs: bool = False,
    ):
        self.opts = options
        self.cfg = companion_config
        self.clock = clock
        self.vehicle = companion_config.nav.vehicle
        self.feed = CompanionFeed(companion_config)  # the input path the replay runs too
        self.companion, self.asm, self.record = self.feed.companion, self.feed.asm, self.feed.record
        self.counters: Counter[str] = Counter()
        self.status = "waiting for the vehicles"
        self.child = None  # a process whose exit ends the run (coopnav demo's simulator)
        self.latencies_s: list[float] | None = [] if record_latency else None
        self.outputs: list | None = [] if keep_outputs else None  # every companion output
        self._stop = threading.Event()
        self.tlog: TlogWriter | None = None
        self.links: list[Link] = []
        self.sup: UgvSupervisor | None = None
        self.sups: dict[str, UgvSupervisor] = {}  # per UGV link, by vehicle name
        self.dashboard = None
        names = list(options.ugv_urls)
        if tuple(names) != tuple(companion_config.ugvs):
            raise ValueError(f"{len(names)} UGV link(s) for the companion's UGVs "
                             f"{', '.join(companion_config.ugvs)}")  # fmt: skip
        try:
            if options.tlog is not None:
                self.tlog = TlogWriter(options.tlog)
            for url in (options.uav_url, *options.ugv_urls.values()):
                self.links.append(
                    Link(url, sysid=COMPANION_SYSID, compid=COMPANION_COMPID,
                         codec=Codec(vehicles=dict(VEHICLE_OF_SYSID)),
                         signing_key=options.signing_key, tlog=self.tlog, lock_peer=True,
                         kernel_timestamps=record_latency, coalesce=True)
                )  # fmt: skip
            self.uav_link = self.links[0]
            self.ugv_links = dict(zip(names, self.links[1:], strict=True))
            self.ugv_link = self.ugv_links["ugv"]
            for name, sysid in zip(names, (2, 3), strict=False):
                self.sups[name] = UgvSupervisor(
                    self.ugv_links[name], backend=options.ugv_backend, target_sysid=sysid,
                    keep_guided=companion_config.ugv_role == "planned", arm=options.arm,
                    ugv_state=lambda n=name: self.companion.ugvs[n].state,
                )  # fmt: skip
            self.sup = self.sups["ugv"]
            self.mission = MissionDownload(self.uav_link.codec.m, 1, 1, self.vehicle)
            self.navout = NavOutputs(self.uav_link, options.outputs, options.output_hz,
                                     origin_lla_deg=companion_config.origin_lla)  # fmt: skip
        except BaseException:
            self._close_io()
            raise
        self.stats = {"uav": LinkStats("UAV", self.uav_link)}
        for name, lk in self.ugv_links.items():
            self.stats[name] = LinkStats(name.upper().replace("UGV2", "UGV 2"), lk)
        self.views = ViewBuilder(companion_config.strategy)
        if console is not None:
            from coopnav_mav.ui.live import LiveDashboard

            self.dashboard = LiveDashboard(console)
        self._hb_m = self.uav_link.codec.m
        self._next_hb = -math.inf
        self._t0 = clock()
        self._first_epoch_t: float | None = None
        self._last_epoch_t: float | None = None
        self._last_fix_pos: np.ndarray | None = None
        self._pending_acks: dict[str, tuple[EpochEnd, float, bool, int]] = {}  # per UGV link
        self._waiting_rx_ns = dict.fromkeys(self.stats, 0)  # arrival of each link's last WAITING
        self._notices_seen = 0
        self.uav_lost = False
        self.ugv_lost = False  # any UGV's link
        self._ugv_lost = dict.fromkeys(self.ugv_links, False)
        self._lost_since = 0.0
        self._next_coast = 0.0
        self.epochs = 0
        self.summary: dict | None = None
        self.exported = None  # what --export wrote (coopnav_mav.export.ExportFiles)
        self.end_reason: str | None = None
        self.exit_code = 0
        self.stopped_by: str | None = None  # the signal's name that stopped the run
        self._next_progress = self._t0 + PROGRESS_PERIOD_S
        self._closed = False

    # ------------------------------------------------------------------ lifecycle
    def stop(self, by: str | None = None) -> None:
        """Ask the loop to end (any thread, a signal handler included); ``by``: the
        signal's name, for the end reason."""
        if by is not None and self.stopped_by is None:
            self.stopped_by = by
        self._stop.set()

    def run(self) -> int:
        """Run until told to stop, the duration is over, the simulator finished or no
        vehicle came within ``wait_s``; close (summary, tlog); the exit status (0, or
        :data:`EXIT_NO_VEHICLE`)."""
        try:
            if self.dashboard is not None:
                self.dashboard.start()
            with settled_heap():
                while not self._stop.is_set():
                    if self.step():
                        break
            if self.end_reason is None:
                self.end_reason = f"stopped by {self.stopped_by or 'request'}"
                self.status = self.end_reason
        finally:
            self.close()
        return self.exit_code

    def step(self) -> bool:
        """One pass of the loop (module docstring); True when the run is over."""
        now = self.clock()
        if now >= self._next_hb:
            self._heartbeats()
            self._next_hb = now + HEARTBEAT_PERIOD_S
        wait_any(self.links, WAIT_S)
        now = self.clock()
        for name, link in (("uav", self.uav_link), *self.ugv_links.items()):
            # one link at a time: the UAV's epoch is fused while the UGV's is on its way
            self._read(name, link, now)
            for rel in self.feed.releases(flush=self.uav_lost):
                self._release(rel, now)
        for sup in self.sups.values():
            sup.tick(now)
        for msg in self.mission.tick(now):
            self.uav_link.send(msg)
        self.navout.tick()
        self._flush_ack(now)
        self._notices()
        self._watch_links(now)
        self._flush()
        if self.opts.progress and self.dashboard is None and now >= self._next_progress:
            print(self._progress_line(), file=sys.stderr, flush=True)
            self._next_progress = now + PROGRESS_PERIOD_S
        reason = self._over(now)
        if reason is None:
            return False
        self.end_reason = self.status = reason
        return True

    def _over(self, now: float) -> str | None:
        """Why the run is over (None: it is not)."""
        if self.asm.finished:
            for rel in self.feed.releases(flush=True):  # realtime: the last epoch may be open
                self._release(rel, now)
            return "the simulator finished"
        if self.child is not None and self.child.poll() is not None:
            return "the simulator stopped"
        w = self.opts.wait_s
        if w is not None and not math.isfinite(self.stats["uav"].last_s) and now - self._t0 >= w:
            self.exit_code = EXIT_NO_VEHICLE
            return f"no vehicle on the UAV link within {w:g} s"
        d = self.opts.duration_s
        if d is not None and self._first_epoch_t is not None:
            if self._last_epoch_t - self._first_epoch_t >= d - 1e-6:
                return f"{d:g} s of flight done (--duration)"
        return None

    def close(self) -> None:
        """Stop the dashboard, write the summary, close MAVSDK, the links and the tlog."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.dashboard is not None:
                self.dashboard.update(self._view(self.clock()))
                self.dashboard.stop()
            record = self.record.build()
            self.summary = self.make_summary(record)
            if self.opts.summary_json is not None:
                write_json(self.opts.summary_json, self.summary)
            if self.opts.export_dir is not None:
                self._export(record)
        finally:
            self._close_io()

    def _export(self, record) -> None:
        """``--export DIR``: the run for other viewers (:mod:`coopnav_mav.export`); a
        failure now, after the run, is one line (the directory was checked at start)."""
        from coopnav_mav.cliutil import UserError
        from coopnav_mav.export import write_export

        try:
            files = write_export(record, self.opts.export_dir)
        except UserError as exc:
            print(f"coopnav: --export: {exc}", file=sys.stderr)
            return
        self.exported = files

    def _close_io(self) -> None:
        for sup in self.sups.values():
            sup.close()
        for lk in self.links:
            lk.close()
        if self.tlog is not None:
            self.tlog.close()

    # ------------------------------------------------------------------ input
    def _heartbeats(self) -> None:
        m = self._hb_m
        for sup in self.sups.values():
            sup.send_heartbeat()
        self.uav_link.send(
            m.MAVLink_heartbeat_message(
                m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE, 3
            )
        )

    def _read(self, name: str, link: Link, now: float) -> None:
        frames = link.recv_frames()
        if not frames:
            return
        self.stats[name].note(frames, now)
        decode = link.codec.decode
        push = self.feed.push
        ugv = name != "uav"
        sup = self.sups.get(name)
        if not ugv and not self.mission.started:
            for msg in self.mission.request(now):  # the UAV is there: ask for its mission
                link.send(msg)
        target_id = link.codec.layouts.POSITION_TARGET_GLOBAL_INT.msgid
        for i, fr in enumerate(frames):
            if ugv:
                sup.on_frame(fr)
            for it in decode(fr):
                if isinstance(it, EVENT_TYPES):
                    if ugv and type(it) is VehicleState and it.vehicle != self.vehicle:
                        sup.on_state(it)
                    push(name, it)
                elif isinstance(it, SimStatus):
                    push(name, it)
                    if it.state == "waiting" and link.rx_unix_ns:  # the epoch's last datagram
                        self._waiting_rx_ns[name] = link.rx_unix_ns[i]
                elif ugv and hasattr(it, "get_type"):
                    sup.on_message(it, now)
                elif hasattr(it, "get_type"):
                    self.navout.on_message(it)
                    self._mission_message(it, now)
            if ugv and fr.msgid == target_id:
                tgt = link.codec.session.target(fr.sysid)
                if tgt is not None:
                    sup.on_target_report(tgt)

    def _mission_message(self, msg, now: float) -> None:
        """The UAV's answers to the mission download; its mission, once whole, to the
        companion (through the feed, as the replay gives it)."""
        was = self.mission.done
        replies, mission = self.mission.on_message(msg, self._last_epoch_t or 0.0, now)
        for r in replies:
            self.uav_link.send(r)
        if mission is not None and not was:
            self.feed.push("uav", mission)

    def _release(self, rel: Release, now: float) -> None:
        if self.navout.active:  # its instants, on the last epoch's solution
            for ev in rel.events:
                if type(ev) is ImuSample and ev.vehicle == self.vehicle:
                    self.navout.on_time(ev.t_gps_s)
        outs = self.feed.release(rel)
        if self.feed.last_error is not None:
            self.status = f"companion error: {self.feed.last_error}"[:120]
            self.feed.last_error = None
        for ev in rel.events:
            tp = type(ev)
            if tp is StandaloneFix and ev.vehicle == self.vehicle and ev.fix_type >= 2:
                if np.all(np.isfinite(ev.pos_ecef_m)):
                    self._last_fix_pos = ev.pos_ecef_m
        if rel.end is not None:
            self._end_epoch(rel.end, outs, now)

    # ------------------------------------------------------------------ output
    def _end_epoch(self, end: EpochEnd, outs: list, now: float) -> None:
        self.epochs += 1  # how it closed: self.asm.counters["closed_*"]
        if self._first_epoch_t is None:
            self._first_epoch_t = end.t_gps_s
        self._last_epoch_t = end.t_gps_s
        sol = next((o for o in outs if isinstance(o, NavSolution)), None)
        # the wire's planner status is the first UGV's (COOPNAV_PLANNER_STATUS names none)
        status = next((o for o in outs if isinstance(o, PlannerStatus) and o.vehicle == "ugv"),
                      None)  # fmt: skip
        cmds = {o.vehicle: o for o in outs if isinstance(o, UgvGoto | UgvHold)}
        if self.outputs is not None:
            self.outputs.extend(outs)
        lockstep = self.asm.lockstep
        sent = dict.fromkeys(self.sups, False)  # the commands first: they move something
        for name, cmd in cmds.items():
            if name in self.sups:
                sent[name] = self.sups[name].command(cmd, lockstep=lockstep)
        wire = sol if sol is not None else (self._placeholder(end) if lockstep else None)
        if wire is not None:
            self.uav_link.send(wire)
        if status is not None:
            self.uav_link.send(status)
        if sol is not None and self.navout.active:
            # the epoch's own snapshot (the companion's, taken at its end): never a second
            snap = self.companion.last_snapshot if usable(sol) else None
            self.navout.on_solution(sol, snap)
        if lockstep:
            for name, sup in self.sups.items():
                self._pending_acks[name] = (end, now, sent[name], sup.deferred_sent)
            self._flush_ack(now)
        self._flush()  # the epoch's answer: one datagram a link
        if sent["ugv"] and self.latencies_s is not None:  # from the epoch's last datagram
            if lockstep:  # the one that carried WAITING, the later of the two links'
                last = max(self._waiting_rx_ns.values())
            else:
                last = max(lk.last_rx_unix_ns for lk in self.links)
            self.latencies_s.append((time.time_ns() - last) * 1e-9)
        if not self.uav_lost:
            self.status = self._status_line(lockstep, sol)
        if self.dashboard is not None:
            self.dashboard.update(self._view(now))

    def _flush(self) -> None:
        """What this pass sent, several frames to a datagram (``Link(coalesce=True)``)."""
        for lk in self.links:
            lk.flush()

    def _flush_ack(self, now: float) -> None:
        """Lockstep: the epoch's COOPNAV_EPOCH_ACK once the supervisor has nothing in
        flight (:meth:`UgvSupervisor.lockstep_ack_ready`; at the latest after
        :data:`ACK_WAIT_S`); GOTO when the epoch's waypoint went out, at once or held back
        until the UGV was ready."""
        for name in list(self._pending_acks):
            end, since, sent, deferred = self._pending_acks[name]
            sup = self.sups[name]
            if not sup.lockstep_ack_ready(now) and now - since <= ACK_WAIT_S:
                continue
            sent = sent or sup.deferred_sent > deferred
            act = "goto" if sent else "hold"
            ack = EpochAck(end.t_gps_s, end.epoch_seq, act, sup.target_sysid)
            self.ugv_links[name].send(ack)
            del self._pending_acks[name]

    def _notices(self) -> None:
        """The supervisor's one-line notices (a command given up): the status line, and
        stderr when headless."""
        notices = [t for sup in self.sups.values() for t in sup.notices]
        new = sum(sup.counters["gave_up"] for sup in self.sups.values()) - self._notices_seen
        if new <= 0:
            return
        self._notices_seen += new
        for text in notices[-new:]:
            self.status = f"UGV: {text}"[:160]
            if self.dashboard is None:
                print(f"coopnav: UGV: {text}", file=sys.stderr, flush=True)

    def _placeholder(self, end: EpochEnd) -> NavSolution | None:
        """Lockstep before the filter has started: the handshake still wants a
        COOPNAV_NAV_SOLUTION for the epoch; one flagged not initialised, at the UAV's
        standalone fix (or the UGV's position), with a 1 km sigma."""
        pos = self._last_fix_pos
        ugv = self.companion.ugv
        if pos is None and ugv is not None and np.all(np.isfinite(ugv.pos_ecef_m)):
            pos = ugv.pos_ecef_m
        if pos is None:
            return None
        cov = np.eye(3) * PLACEHOLDER_SIGMA_M**2
        return NavSolution(end.t_gps_s, end.epoch_seq, np.asarray(pos, float), np.zeros(3), cov)

    # ------------------------------------------------------------------ link health
    def _watch_links(self, now: float) -> None:
        uav_silent = now - self.stats["uav"].last_s > UAV_LOST_S
        if uav_silent and not self.uav_lost and math.isfinite(self.stats["uav"].last_s):
            self.uav_lost = True
            self._lost_since = now
            self._next_coast = now
            self.counters["uav_link_lost"] += 1
            self.navout.stop()
            self.status = "UAV link lost: coasting on the last solution"
            if self.companion.ugv is not None and not self.asm.lockstep:
                for name, sup in self.sups.items():
                    sup.command(UgvHold(self._last_epoch_t or 0.0, vehicle=name), lockstep=False)
        elif self.uav_lost and not uav_silent:
            self.uav_lost = False
            self.counters["uav_link_restored"] += 1
            self.status = "UAV link back"
        if self.uav_lost and now >= self._next_coast:
            self._coast(now)
            self._next_coast = now + COAST_PERIOD_S
        for name in self.ugv_links:
            st = self.stats[name]
            silent = now - st.last_s > UGV_LOST_S
            if silent and not self._ugv_lost[name] and math.isfinite(st.last_s):
                self._ugv_lost[name] = True
                self.counters["ugv_link_lost"] += 1
                self.status = f"{st.name} link lost: it holds on its failsafe"
            elif self._ugv_lost[name] and not silent:
                self._ugv_lost[name] = False
                self.counters["ugv_link_restored"] += 1
                self.status = f"{st.name} link back" + (
                    ": restoring GUIDED" if self.opts.arm else ""
                )
        self.ugv_lost = any(self._ugv_lost.values())

    def _coast(self, now: float) -> None:
        """The last solution carried on by its velocity, DEGRADED, its sigma growing."""
        last = self.companion.last_solution
        if last is None:
            return
        dt = now - self._lost_since
        vel = np.asarray(last.vel_ecef_mps, float)
        cov = np.asarray(last.pos_cov_enu_m2, float) + np.eye(3) * (COAST_SIGMA_MPS * dt) ** 2
        sol = NavSolution(
            last.t_gps_s + dt, last.epoch_seq, np.asarray(last.pos_ecef_m, float) + vel * dt,
            vel, cov, last.clock_bias_m, health=NavHealth.INITIALISED | NavHealth.DEGRADED,
        )  # fmt: skip
        self.uav_link.send(sol)
        self.counters["coasting_solutions"] += 1
        if self.dashboard is not None:
            self.dashboard.update(self._view(now, stale=True, solution=sol))

    # ------------------------------------------------------------------ reporting
    def _status_line(self, lockstep: bool, sol: NavSolution | None) -> str:
        sup = self.sup
        if sol is None:
            return "starting the filter"
        if self.ugv_lost:
            return "UGV link lost: it holds on its failsafe"
        waiting = sup.wait_reason()
        if waiting is not None:
            return waiting
        clock = "lockstep" if lockstep else "realtime"
        return f"running ({clock}), epoch {sol.epoch_seq}"

    def _view(self, now: float, stale: bool = False, solution: NavSolution | None = None):
        links = tuple(s.view(now) for s in self.stats.values())
        sup = self.sup
        modes = {name: (s.mode or "", bool(s.armed)) for name, s in self.sups.items()}
        sol = solution if solution is not None else self.companion.last_solution
        truth = self.feed.truth.get(self.vehicle)
        if sol is not None:  # the truth at the solution's time, not the newest one
            truth = self.feed.truth_near(self.vehicle, sol.t_gps_s)
        return self.views.build(
            self.companion, epoch=self.companion.epoch, links=links, ugv_mode=sup.mode or "",
            ugv_armed=sup.armed, status=self.status, elapsed_s=now - self._t0,
            stale=stale or self.uav_lost, solution=solution, truth=truth, site=self.opts.site,
            ugv_modes=modes,
        )  # fmt: skip

    def view(self):
        """The dashboard's view of this instant (what the dashboard draws next)."""
        return self._view(self.clock())

    def _progress_line(self) -> str:
        sol = self.companion.last_solution
        if not math.isfinite(self.stats["uav"].last_s):
            return f"coopnav: {self.clock() - self._t0:.0f} s: waiting for the vehicles"
        if sol is None:
            return f"coopnav: epoch {self.epochs}: filter not started ({self.status})"
        sig = float(np.sqrt(max(np.trace(np.asarray(sol.pos_cov_enu_m2, float)), 0.0)))
        tr = self.feed.truth_near(self.vehicle, sol.t_gps_s)
        err = ""
        if tr is not None:
            err = f"error {np.linalg.norm(np.asarray(sol.pos_ecef_m) - tr.pos_ecef_m):6.2f} m, "
        return (
            f"coopnav: t+{sol.t_gps_s - (self._first_epoch_t or sol.t_gps_s):5.0f} s: {err}"
            f"sigma {sig:6.2f} m, PDOP {sol.pdop_gnss:5.2f} GNSS / {sol.pdop_aug:5.2f} with UWB, "
            f"{sum(s.waypoints_sent for s in self.sups.values())} waypoints; {self.status}"
        )

    def make_summary(self, record=None) -> dict:
        """The run's summary (``run_summary``: :data:`~coopnav_mav.core.runrecord.SUMMARY_KEYS`)."""
        rejected: Counter[str] = Counter()
        n_in = n_out = 0
        for lk in self.links:
            rejected.update(rejections(lk.counters))
            n_in += lk.counters.get("rx_frames", 0)
            n_out += lk.counters.get("tx_frames", 0)
        rejected.update(self.feed.rejected())
        counters = RunCounters(
            messages_in=n_in,
            messages_out=n_out,
            acks=sum(s.acks for s in self.sups.values()),
            rejected=dict(rejected),
            waypoints_sent=sum(s.waypoints_sent for s in self.sups.values()),
            strategy=self.cfg.strategy,
            epochs=self.epochs,
            keepout_radius_m=keepout_radius_m(self.feed.cfg),
        )
        return run_summary(record if record is not None else self.record.build(), counters)
