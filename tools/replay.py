"""``coopnav replay LOG [LOG ...] [--report DIR] [--json FILE] [--speed X|max] [--dashboard]
[--strategy S]``: look again at a flight.

For each LOG it prints what the log holds (:mod:`.logsummary`: messages, span, corrupt
chunks, which of the filter's inputs are missing and what can still be done).  A log the
companion can run on (IMU and raw GNSS present: our own tlogs) is then replayed record by
record, each file with a fresh receive session, through :func:`run_companion` -- paced by
``--speed`` (default ``max``), with a progress bar over the bytes read when stderr is a
terminal -- into a :class:`~coopnav_mav.core.runrecord.RunRecord`, whose figures and
summary go to ``--report DIR`` (one sub-directory per log when there are several) and
``--json FILE``.

Until the companion core exists (``Companion(config).step``, the lead's), the replay
builds the record from what the log itself recorded of the live run (its
COOPNAV_NAV_SOLUTION / COOPNAV_PLANNER_STATUS frames): ``mode`` "recorded" in the JSON.
:func:`make_step` is the one place to plug the companion in; with it, ``mode`` becomes
"replayed" and ``--strategy``/``--dashboard`` take effect.

Exit status: 0 when every log was read (whether or not the companion can run on it); 2 for
a bad flag, a missing, unreadable, empty or unknown file, or an output that cannot be
written, with one line on stderr each.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from coopnav_mav.cliutil import OneLineParser, UserError
from coopnav_mav.core.enums import STRATEGIES
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.masks import Mask
from coopnav_mav.core.runrecord import RecordBuilder, RunCounters, RunRecord, run_summary
from coopnav_mav.core.types import NavSolution, PlannerStatus, UgvGoto, UgvHold

from .logread import LogError, TlogReader, file_size
from .logsummary import LogSummary, render, summarize
from .outputs import check_dir_writable, check_writable, write_json
from .progress import Pacer, paced, parse_speed, progress, track_bytes

PROG = "coopnav replay"

Record = tuple[float, bytes]
Step = Callable[[object], list]
"""``Companion(config).step``: one input event -> the outputs it caused."""

RECORDED_OUTPUTS = (NavSolution, PlannerStatus, UgvGoto, UgvHold)
"""What a live run sent and its tlog recorded: a re-run makes its own, so these are not
fed to it as inputs."""

REJECTION_COUNTERS = frozenset({
    "bad_prefix", "truncated", "bad_incompat", "unknown_id", "bad_crc", "unsigned",
    "bad_signature", "replayed", "nonfinite", "out_of_range", "no_time_ref", "epoch_mismatch",
    "incomplete_epoch", "bad_payload",
})  # fmt: skip
"""The framer's and the codec's counters that are rejections (the others count traffic)."""


class CompanionUnavailable(Exception):
    """The companion core is not plugged in yet (:func:`make_step`)."""


# ------------------------------------------------------------------------------ the hook


def make_step(strategy: str | None, *, dashboard: bool = False) -> Step:
    """HOOK (lead): return ``Companion(config).step`` for ``strategy`` (None: the
    configuration's own), with the dashboard fed when ``dashboard``.

    The replay calls it once per log (a fresh companion per file, like the fresh receive
    session).  Events arrive in the log's order; the end of each epoch is in the log as
    COOPNAV_SIM_STATUS(WAITING, k) (lockstep runs) or must come from the companion's own
    deadline rule -- whatever ``Companion.step`` does live, so that a replay of our own
    log reproduces the live solution.  Until then it raises :class:`CompanionUnavailable`,
    and :func:`run_companion` builds the record from the log's recorded outputs."""
    raise CompanionUnavailable("the companion core (Companion.step) is not plugged in yet")


@dataclass
class ReplayResult:
    """One log replayed: the record, the counters for the summary, and how it was made."""

    record: RunRecord
    counters: RunCounters
    mode: str  # "replayed" (through Companion.step) | "recorded" (the log's own outputs)
    recorded_strategy: str = ""  # the strategy the log's own planner status reported
    traffic: Counter = field(default_factory=Counter)  # every codec counter


def run_companion(
    records: Iterable[Record],
    strategy: str | None = None,
    *,
    step: Step | None = None,
    frame: LocalFrame | None = None,
    mask: Mask | None = None,
    signing_key: bytes | None = None,
) -> ReplayResult:
    """Replay one log's records: frames -> our codec (a fresh receive session) -> items.

    With ``step`` (``Companion.step``, :func:`make_step`) every item that is not a recorded
    output goes to it and to the record, and so does every output it returns.  Without,
    every item goes to the record: the run as the log recorded it.  ``frame``/``mask``:
    the record's local frame and sky mask (default: at the first solution; none)."""
    from coopnav_mav.link.codec import Codec
    from coopnav_mav.link.framing import FrameParser
    from coopnav_mav.link.signing import Verifier

    codec = Codec()
    verifier = Verifier(signing_key) if signing_key is not None else None
    parser = FrameParser(codec.crc_extra, verifier=verifier, counters=codec.counters)
    builder = RecordBuilder(frame, mask=mask)
    add = builder.add
    n_in = acks = targets = 0  # targets: the guided targets the live run sent
    recorded = ""
    for _t, raw in records:
        for fr in parser.feed(raw):
            n_in += 1
            for item in codec.decode(fr):
                if isinstance(item, PlannerStatus):
                    recorded = item.strategy
                if step is not None and isinstance(item, RECORDED_OUTPUTS):
                    continue
                add(item)
                kind = item.get_type() if hasattr(item, "get_type") else ""
                acks += kind == "COMMAND_ACK"
                targets += kind == "SET_POSITION_TARGET_GLOBAL_INT"
                if step is not None:
                    for out in step(item):
                        add(out)
    rejected = {k: v for k, v in codec.counters.items() if k in REJECTION_COUNTERS and v}
    counters = RunCounters(
        messages_in=n_in,
        acks=acks,
        rejected=rejected,
        waypoints_sent=None if step else targets,
        strategy=strategy if step else None,
    )
    mode = "replayed" if step else "recorded"
    return ReplayResult(builder.build(), counters, mode, recorded, Counter(codec.counters))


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
    p.add_argument("--report", metavar="DIR", help="write the figures and summary.json here")
    p.add_argument("--json", metavar="FILE", help="write the log summaries and run summaries")
    p.add_argument(
        "--speed", type=_speed, default=None, metavar="X|max",
        help="replay at X times real time, or max (default) as fast as the CPU allows",
    )  # fmt: skip
    p.add_argument("--dashboard", action="store_true", help="show the live dashboard")
    p.add_argument("--strategy", choices=STRATEGIES, default=None, metavar="S",
                   help=f"replan with another strategy ({', '.join(STRATEGIES)})")  # fmt: skip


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
    try:
        check_writable(args.json)
        check_dir_writable(args.report)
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
                        "report": [], "notes": []})  # fmt: skip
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
    bar = progress(sys.stderr.isatty(), total, "replay", unit="bytes")
    with bar as advance:
        for s in ready:
            e = by_path[s.path]
            step = None
            try:
                step = make_step(args.strategy, dashboard=args.dashboard)
            except CompanionUnavailable as why:
                e["notes"].append(f"{why}: the record is the run as the log recorded it")
                if args.strategy or args.dashboard:
                    e["notes"].append("--strategy and --dashboard need the companion: ignored")
            reader = TlogReader(s.path)
            records: Iterator[Record] = track_bytes(
                iter(reader), lambda r=reader: r.stats.pos_bytes, advance
            )
            res = run_companion(paced(records, Pacer(args.speed)), args.strategy, step=step)
            rec = res.record
            if step is not None and args.strategy:
                e["notes"].append(strategy_note(args.strategy, res.recorded_strategy))
            if rec.n_epochs == 0:
                e["notes"].append("no navigation solution in this run: nothing to report")
            e["mode"] = res.mode
            e["run"] = run_summary(rec, res.counters) if rec.n_epochs else None
            if args.report and rec.n_epochs:
                from .report import write_report

                d = args.report
                if len(ready) > 1:
                    d = os.path.join(d, Path(s.path).stem)
                files = write_report(rec, d, summary=e["run"])
                e["report"] = list(files.written)
                e["notes"] += [f"{k} not drawn: {why}" for k, why in files.skipped.items()]
            if e["run"] is not None:
                out.print(f"{s.path}: {res.mode} run: {run_line(e['run'], rec.n_epochs)}")
            for note in e["notes"]:
                out.print(f"{s.path}: {note}")
            if e["report"]:
                out.print(f"{s.path}: report in {os.path.dirname(e['report'][0])}")


def run_line(summary: dict, n_epochs: int) -> str:
    """One line of a run summary (the JSON's numbers, rounded for reading)."""

    def f(x, fmt=".2f"):
        return "-" if x is None else format(x, fmt)

    rms = summary["rms_enu_m"]
    return (
        f"{n_epochs} epochs over {summary['duration_s']:.0f} s, strategy {summary['strategy']}; "
        f"RMS E/N/U {'/'.join(f(v) for v in rms) if rms else '- (no truth)'} m; "
        f"PDOP median GNSS {f(summary['pdop_gnss_median'])}, "
        f"augmented {f(summary['pdop_aug_median'])}; "
        f"UWB used {summary['uwb_used']}, rejected {summary['uwb_rejected']}; "
        f"UGV path {summary['ugv_path_m']:.1f} m"
    )


if __name__ == "__main__":
    raise SystemExit(main())
