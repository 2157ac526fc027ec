"""``coopnav replay LOG [LOG ...] [--report DIR] [--json FILE] [--speed X|max] [--dashboard]
[--strategy S] [--config FILE.toml]``: look again at a flight.

For each LOG it prints what the log holds (:mod:`.logsummary`: messages, span, corrupt
chunks, which of the filter's inputs are missing and what can still be done).  A log the
companion can run on (IMU and raw GNSS present: our own tlogs) is then replayed frame by
frame, each file with a fresh receive session and a fresh companion, through the live
app's own input path (:func:`run_companion`: the app's
:class:`~coopnav_mav.core.feed.CompanionFeed`, its epoch assembler, ``Companion.step`` and
record) -- paced by ``--speed`` (default ``max``), with a progress bar over the bytes read
when stderr is a terminal and the live dashboard with ``--dashboard`` -- into a
:class:`~coopnav_mav.core.runrecord.RunRecord`, whose figures and summary go to
``--report DIR`` (one sub-directory per log when there are several) and ``--json FILE``.

The companion runs the strategy the log's own planner status reports (so our own log
reproduces its live run) unless ``--strategy`` says otherwise, with the settings of
``--config`` (as ``coopnav run --config``).  A recorded UGV cannot be moved after the fact:
with another strategy the planner's targets are its own, but the ranges and the UGV's
positions are the recorded ones (:func:`strategy_note`).

Exit status: 0 when every log was read (whether or not the companion can run on it); 2 for
a bad flag, a missing, unreadable, empty or unknown file, a bad config file, or an output
that cannot be written, with one line on stderr each.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from coopnav_mav.cliutil import OneLineParser, UserError, settled_heap
from coopnav_mav.core.enums import DIFFERENTIAL_MODES, NO_STRATEGY, PLANNER_STRATEGIES, UGV_ROLES

from .logread import LogError, TlogReader, file_size
from .logsummary import LogSummary, render, summarize
from .outputs import check_dir_writable, check_writable, write_json
from .progress import Pacer, paced, parse_speed, progress, track_bytes

if TYPE_CHECKING:  # ``coopnav replay --help`` is built without numpy: imports are lazy
    from coopnav_mav.core.frames import LocalFrame
    from coopnav_mav.core.masks import Mask
    from coopnav_mav.core.runrecord import RunCounters, RunRecord

PROG = "coopnav replay"
COMPANION_COMPID = 191
"""coopnav_mav.link.messages.COMPANION_COMPID (a test holds them equal), not imported:
importing the link loads pymavlink's dialect, which a summary of a log never needs."""
RECORDED_SCAN_FRAMES = 20_000  # the recorded strategy is looked for in the first frames

Record = tuple[float, bytes]


# ------------------------------------------------------------------------- the replay


@dataclass
class ReplayResult:
    """One log replayed: the record, the counters for the summary, and how it was made.
    ``outputs``: every output of the companion, in order (with ``keep_outputs``)."""

    record: RunRecord
    counters: RunCounters
    mode: str  # "replayed" (through Companion.step) | "recorded" (the log's own outputs)
    recorded_strategy: str = ""  # the strategy the log's own planner status reported
    traffic: Counter = field(default_factory=Counter)  # every codec counter
    outputs: list | None = None


def _frames(records: Iterable[Record], signing_key: bytes | None = None):
    """A fresh codec (a fresh receive session: one per file) and the log's frames through
    our framer (the signature with ``signing_key``; not the CRC again: the records come
    from a :class:`~coopnav_tools.logread.TlogReader`, which accepts only frames whose CRC
    it checked), counted in the codec's counters."""
    from coopnav_mav.link.codec import Codec
    from coopnav_mav.link.framing import FrameParser
    from coopnav_mav.link.signing import Verifier

    codec = Codec()
    verifier = Verifier(signing_key) if signing_key is not None else None
    parser = FrameParser(codec.crc_extra, verifier=verifier, counters=codec.counters,
                         check_crc=False)  # fmt: skip
    return codec, (fr for _t, raw in records for fr in parser.feed(raw))


def _rejections(codec) -> Counter:
    """The codec's rejections, as the live app counts its links' (one definition)."""
    from coopnav_mav.link.codec import rejections

    return Counter(rejections(codec.counters))


def _source(fr, vehicles: dict[int, str]) -> str | None:
    """The link a logged frame came in on: "uav" or "ugv" by its system id (the vehicles'
    ids, as the live app's codec maps them), None for a companion's own frame (component
    191, MAV_COMP_ID_ONBOARD_COMPUTER: what the live run sent)."""
    if fr.compid == COMPANION_COMPID:
        return None
    return vehicles.get(fr.sysid, "uav")


def recorded_strategy(records: Iterable[Record], limit: int = RECORDED_SCAN_FRAMES) -> str:
    """The strategy the log's first COOPNAV_PLANNER_STATUS reports ("" if none within the
    first ``limit`` frames): the strategy a replay runs by default, to reproduce the run."""
    from coopnav_mav.core.types import PlannerStatus

    codec, frames = _frames(records)
    for n, fr in enumerate(frames, 1):
        if fr.compid == COMPANION_COMPID:
            for item in codec.decode(fr):
                if isinstance(item, PlannerStatus):
                    return item.strategy
        if n >= limit:
            break
    return ""


SCENARIO_NOTE = re.compile(r"^coopnav-sim: scenario (\S+) seed (-?\d+)$")
"""The simulator's STATUSTEXT naming its scenario (``sitl_sim.mavsim.scenario_note``)."""


def recorded_scenario(records: Iterable[Record], limit: int = RECORDED_SCAN_FRAMES):
    """``(scenario, seed)`` as the simulator's STATUSTEXT names them in the log's first
    ``limit`` frames, or None (a log of real vehicles, or a scenario it could not name)."""
    codec, frames = _frames(records)
    statustext = codec.m.MAVLINK_MSG_ID_STATUSTEXT
    for n, fr in enumerate(frames, 1):
        if fr.msgid == statustext and fr.compid != COMPANION_COMPID:
            for item in codec.decode(fr):
                text = getattr(item, "text", "")
                text = text.decode(errors="replace") if isinstance(text, bytes) else str(text)
                m = SCENARIO_NOTE.match(text.rstrip("\x00").strip())
                if m:
                    return m.group(1), int(m.group(2))
        if n >= limit:
            break
    return None


def scenario_mask(scenario: str, seed: int):
    """The sky mask of a simulated run: the scenario resolved with its seed (the wall's or
    street's azimuth is drawn from it).  A :class:`UserError` when it cannot be loaded."""
    from sitl_sim.scenario import load_scenario

    try:
        return load_scenario(scenario, seed=seed).mask
    except ValueError as exc:  # ScenarioError
        raise UserError(str(exc).splitlines()[0]) from None


def recorded_run(
    records: Iterable[Record], *, frame: LocalFrame | None = None, mask: Mask | None = None
) -> ReplayResult:
    """The run as the log recorded it: every decoded item, the live companion's outputs
    included, into a record in ``frame`` (default: at the first solution) with ``mask``
    for its sky plot.  Nothing is recomputed (``mode`` "recorded")."""
    from coopnav_mav.core.runrecord import RecordBuilder, RunCounters
    from coopnav_mav.core.types import PlannerStatus

    codec, frames = _frames(records)
    builder = RecordBuilder(frame, mask=mask)
    n_in = acks = targets = 0  # targets: the guided targets the live run sent
    recorded = ""
    for fr in frames:
        n_in += 1
        for item in codec.decode(fr):
            if isinstance(item, PlannerStatus):
                recorded = item.strategy
            builder.add(item)
            kind = item.get_type() if hasattr(item, "get_type") else ""
            acks += kind == "COMMAND_ACK"
            targets += kind == "SET_POSITION_TARGET_GLOBAL_INT"
    counters = RunCounters(messages_in=n_in, acks=acks, rejected=dict(_rejections(codec)),
                           waypoints_sent=targets)  # fmt: skip
    return ReplayResult(builder.build(), counters, "recorded", recorded, Counter(codec.counters))


def run_companion(
    records: Iterable[Record],
    strategy: str | None = None,
    *,
    config=None,
    signing_key: bytes | None = None,
    keep_outputs: bool = False,
    on_epoch: Callable[[object], None] | None = None,
    mask=None,
) -> ReplayResult:
    """Replay one log's records through the live app's input path without its sockets.

    Each frame of a vehicle goes, under the link it came in on (:func:`_source`), to a
    fresh :class:`~coopnav_mav.core.feed.CompanionFeed` -- the app's epoch assembler,
    ``Companion.step`` built from ``config`` (a :class:`CompanionConfig`; default
    ``companion_config(strategy=strategy)``, the app's; with a ``config``, ``strategy``
    replaces its strategy alone),
    and the app's record -- exactly as ``coopnav run`` feeds it, each epoch's end included
    (COOPNAV_SIM_STATUS WAITING on both links in a lockstep log; the realtime rules
    otherwise), so our own lockstep log gives the live run's solution and summary exactly.
    What the live companion sent (component 191) is never an input.  ``on_epoch(feed)``
    after each epoch's end (the dashboard); ``keep_outputs``: every output in
    :attr:`ReplayResult.outputs`; ``mask``: the sky mask of the record (its sky plot)."""
    from coopnav_mav.app.config import companion_config
    from coopnav_mav.core.epochs import EVENT_TYPES
    from coopnav_mav.core.feed import CompanionFeed
    from coopnav_mav.core.runrecord import RunCounters, keepout_radius_m
    from coopnav_mav.core.types import PlannerStatus, SimStatus, UgvGoto
    from coopnav_mav.link.mission import MissionDownload

    if config is None:
        cfg = companion_config(strategy=strategy)
    elif strategy is None:
        cfg = config
    else:
        cfg = replace(config, planner=replace(config.planner, strategy=strategy))
    feed = CompanionFeed(cfg, mask=mask)
    codec, frames = _frames(records, signing_key)
    vehicles = codec.vehicles
    inputs = (*EVENT_TYPES, SimStatus)
    n_in = n_out = acks = gotos = epochs = 0
    recorded = ""
    outputs: list | None = [] if keep_outputs else None

    def release(rels) -> None:
        nonlocal gotos, epochs
        for rel in rels:
            outs = feed.release(rel)
            if outs is None:
                continue
            epochs += 1
            gotos += sum(type(o) is UgvGoto for o in outs)
            if outputs is not None:
                outputs.extend(outs)
            if on_epoch is not None:
                on_epoch(feed)

    planner_id = codec.layouts.COOPNAV_PLANNER_STATUS.msgid
    # the UAV's mission, as the live app downloaded it: its answers are in the log (passive:
    # a replay asks for nothing), the whole of it to the feed where it came whole
    mission = MissionDownload(codec.m, 1, 1, cfg.nav.vehicle, active=False)
    t_last = 0.0
    for fr in frames:
        link = _source(fr, vehicles)
        if link is None:
            n_out += 1
            if fr.msgid != planner_id:  # of what the live companion sent, only its strategy
                continue
        else:
            n_in += 1
        for item in codec.decode(fr):
            if link is None:
                if isinstance(item, PlannerStatus):
                    recorded = item.strategy
            elif isinstance(item, inputs):
                feed.push(link, item)
                t_last = max(t_last, getattr(item, "t_gps_s", t_last))
            elif hasattr(item, "get_type") and item.get_type() == "COMMAND_ACK":
                acks += 1
            elif link == "uav" and hasattr(item, "get_type") and not mission.done:
                got = mission.on_message(item, t_last)[1]
                if got is not None:
                    feed.push("uav", got)
        release(feed.releases())
    release(feed.releases(flush=True))  # realtime: the last epoch may still be open
    rejected = _rejections(codec) + feed.rejected()
    counters = RunCounters(
        messages_in=n_in,
        messages_out=n_out,
        acks=acks,
        rejected=dict(rejected),
        waypoints_sent=gotos,
        strategy=cfg.strategy,
        epochs=epochs,
        keepout_radius_m=keepout_radius_m(feed.cfg),
    )
    return ReplayResult(feed.record.build(), counters, "replayed", recorded,
                        Counter(codec.counters), outputs)  # fmt: skip


def strategy_note(strategy: str, recorded: str) -> str:
    """What ``--strategy`` means for a log whose UGV was driven by ``recorded``."""
    if strategy == recorded or not recorded:
        return f"--strategy {strategy}: the planner runs as in the recorded run"
    return (
        f"--strategy {strategy}: the recorded UGV moved as '{recorded}' drove it and cannot "
        f"be moved after the fact: '{strategy}' is planned and reported each epoch, but the "
        f"UWB ranges and UGV positions are the recorded ones, so the errors and augmented "
        f"PDOP are those of the '{recorded}' path, not of a '{strategy}' path"
    )


# ------------------------------------------------------------------------------- the CLI


def _speed(text: str) -> float | None:
    try:
        return parse_speed(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="+", metavar="LOG", help="tlog or DataFlash .bin file(s)")
    p.add_argument("--report", metavar="DIR",
                   help="write the figures and summary.json here (default: none)")  # fmt: skip
    p.add_argument("--export", metavar="DIR",
                   help="write the replayed run for other viewers: MCAP (Foxglove, "
                   "PlotJuggler), RTKLIB .pos, GeoJSON and CSV (default: none)")  # fmt: skip
    p.add_argument("--json", metavar="FILE",
                   help="write the log summaries and run summaries (default: none)")  # fmt: skip
    p.add_argument(
        "--speed", type=_speed, default=None, metavar="X|max",
        help="replay at X times real time, or max (default) as fast as the CPU allows",
    )  # fmt: skip
    p.add_argument("--dashboard", action="store_true", help="show the live dashboard")
    p.add_argument("--strategy", choices=PLANNER_STRATEGIES, default=None, metavar="S",
                   help=f"replan with another strategy ({', '.join(PLANNER_STRATEGIES)}; "
                   "default: the log's own)")  # fmt: skip
    p.add_argument("--ugv-role", choices=UGV_ROLES, default=None,
                   help="planned, parked or absent (default: the log's own: parked when its "
                        "companion planned nothing, else planned)")  # fmt: skip
    p.add_argument("--differential", choices=DIFFERENTIAL_MODES, default=None,
                   help="the filter's double differences with the UGV's raw GNSS, as "
                        "coopnav run --differential (default: the config file's, else auto)")  # fmt: skip
    p.add_argument("--config", metavar="FILE.toml",
                   help="filter, planner, companion settings (as coopnav run --config; "
                   "default: the built-in defaults)")  # fmt: skip
    p.add_argument("--scenario", metavar="NAME|FILE.toml",
                   help="the simulated run's scenario, for the sky plot's mask (default: the "
                   "one the simulator names in the log, if it does)")  # fmt: skip
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="with --scenario: its seed, which draws the wall's or street's azimuth "
                   "(default 0)")  # fmt: skip


DESCRIPTION = "Summarise logs and replay them through the companion."


def build_parser(prog: str = PROG) -> OneLineParser:
    p = OneLineParser(prog=prog, description=DESCRIPTION)
    _add_args(p)
    return p


def register(subparsers) -> argparse.ArgumentParser:
    """Add ``replay`` to a CLI's subparsers (``args.func(args)`` runs it); the subparsers
    must come from a :class:`~coopnav_mav.cliutil.OneLineParser`."""
    sp = subparsers.add_parser("replay", help=DESCRIPTION, description=DESCRIPTION, strict=True)
    _add_args(sp)
    sp.set_defaults(func=run)
    return sp


def main(argv: list[str] | None = None) -> int:
    """``coopnav replay ...`` / ``python -m coopnav_tools.replay ...``."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run(args)


def run(args: argparse.Namespace) -> int:
    from coopnav_mav.app.config import companion_config
    from coopnav_mav.tomlconfig import ConfigError

    try:
        check_writable(args.json)
        check_dir_writable(args.report)
        if args.export is not None:
            from coopnav_mav.export import check_export

            check_export(args.export)
        if args.config:
            try:
                companion_config(args.config)  # a bad file: one line before any log is read
            except ConfigError as exc:
                raise UserError(str(exc)) from None
        return _run(args)
    except UserError as exc:  # OutputError included
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from rich.console import Console

    out = Console(highlight=False)
    failed = 0
    entries: list[dict] = []
    ready: list[LogSummary] = []
    for path in args.logs:
        try:
            s = summarize(path)
        except LogError as exc:
            print(f"{PROG}: error: {exc}", file=sys.stderr)
            failed += 1
            continue
        out.print(render(s))
        entries.append({"path": s.path, "summary": s.to_json(), "mode": None, "run": None,
                        "report": [], "export": [], "notes": []})  # fmt: skip
        if s.companion_ready:
            ready.append(s)
    if ready:
        _replay_all(args, ready, {e["path"]: e for e in entries}, out)
    if args.json:
        write_json(args.json, {"logs": entries})
    return 2 if failed else 0


def _replay_all(args, ready: list[LogSummary], by_path: dict, out) -> None:
    try:
        total = sum(file_size(s.path) for s in ready)
    except LogError as exc:  # a file that went away since it was summarised
        raise UserError(str(exc)) from None
    dash = _Dashboard(out) if args.dashboard else None
    bar = progress(sys.stderr.isatty() and dash is None, total, "replay", unit="bytes")
    lines: list[str] = []  # printed once the bar (or the dashboard) is gone
    try:
        with bar as advance:
            for s in ready:
                lines += _replay_one(args, s, by_path[s.path], dash, advance, len(ready) > 1)
    finally:
        if dash is not None:
            dash.stop()
    for line in lines:
        out.print(line, soft_wrap=True)


def _replay_one(args, s: LogSummary, e: dict, dash, advance, several: bool) -> list[str]:
    """Replay one log into its entry ``e``; the lines to print about it."""
    from coopnav_mav.app.config import companion_config
    from coopnav_mav.core.runrecord import run_summary

    recorded = recorded_strategy(TlogReader(s.path))
    mask, why = None, ""
    named = (args.scenario, args.seed or 0) if args.scenario else recorded_scenario(
        TlogReader(s.path))  # fmt: skip
    if named is not None:
        try:
            mask = scenario_mask(*named)
        except UserError as exc:
            why = f"the mask of scenario {named[0]} (seed {named[1]}): {exc}"
    else:
        why = "the log does not name its scenario (give --scenario and --seed for the mask)"
    strategy = args.strategy or recorded or None
    role = args.ugv_role
    if strategy == NO_STRATEGY:  # the recorded companion planned nothing
        strategy, role = None, role or "parked"
    reader = TlogReader(s.path)
    records: Iterator[Record] = track_bytes(
        iter(reader), lambda r=reader: r.stats.pos_bytes, advance
    )
    on_epoch = dash.epoch if dash is not None else None
    # the file and the strategy through the app's own merge (the objective follows)
    cfg = companion_config(args.config, strategy, ugv_role=role, differential=args.differential)
    with settled_heap():  # a long log: the collector does not walk the start-up's objects
        res = run_companion(paced(records, Pacer(args.speed)), config=cfg, on_epoch=on_epoch,
                            mask=mask)  # fmt: skip
    rec = res.record
    if args.report and mask is None:
        e["notes"].append(f"sky.png without a mask: {why}")
    if args.strategy:
        e["notes"].append(strategy_note(args.strategy, res.recorded_strategy))
    if rec.n_epochs == 0:
        e["notes"].append("no navigation solution in this run: nothing to report")
    e["mode"] = res.mode
    e["run"] = run_summary(rec, res.counters) if rec.n_epochs else None
    if args.report and rec.n_epochs:
        from .report import write_report

        d = os.path.join(args.report, Path(s.path).stem) if several else args.report
        files = write_report(rec, d, summary=e["run"])
        e["report"] = list(files.written)
        e["notes"] += [f"{k} not drawn: {why}" for k, why in files.skipped.items()]
    if args.export and rec.n_epochs:
        from coopnav_mav.export import write_export

        d = os.path.join(args.export, Path(s.path).stem) if several else args.export
        ex = write_export(rec, d)
        e["export"] = list(ex.written)
        e["notes"] += [f"{k} not exported: {why}" for k, why in ex.skipped.items()]
    lines = [f"{s.path}: {note}" for note in e["notes"]]
    if e["report"]:
        lines.append(f"{s.path}: report in {os.path.dirname(e['report'][0])}")
    if e.get("export"):
        lines.append(f"{s.path}: export in {os.path.dirname(e['export'][0])}")
    if e["run"] is not None:
        lines.append(f"{s.path}: {res.mode} run: {run_line(e['run'])}")
    return lines


class _Dashboard:
    """``--dashboard``: the live app's dashboard, fed at each replayed epoch's end."""

    def __init__(self, console):
        from coopnav_mav.app.viewmodel import ViewBuilder
        from coopnav_mav.ui.live import LiveDashboard

        self.views = ViewBuilder()
        self.live = LiveDashboard(console)
        self.live.start()
        self.epochs = 0

    def epoch(self, feed) -> None:
        self.epochs += 1
        view = self.views.build(
            feed.companion, epoch=None, links=(), ugv_mode="as recorded", ugv_armed=None,
            status=f"replay: epoch {self.epochs}", elapsed_s=0.0,
            truth=feed.truth.get(feed.vehicle),
        )  # fmt: skip
        self.live.update(view)

    def stop(self) -> None:
        self.live.stop()


def run_line(summary: dict) -> str:
    """One line of a run summary, in words (:func:`coopnav_mav.ui.summary.summary_line`)."""
    from coopnav_mav.ui.summary import summary_line

    return summary_line(summary)


if __name__ == "__main__":
    raise SystemExit(main())
