"""The companion's one input path: every driver pushes its events into a :class:`CompanionFeed`.

Items from the two links (the UAV's and the UGV's) go to the pure
:class:`~coopnav_mav.core.epochs.EpochAssembler` (:meth:`CompanionFeed.push`); what it
releases goes, in order, to ``Companion.step`` and to the run's
:class:`~coopnav_mav.core.runrecord.RollingRecord` (:meth:`CompanionFeed.release`), the
epoch's end included.  The assembler alone decides where an epoch ends, for every driver:

* ``coopnav run`` pushes what its sockets decode, ``coopnav replay`` what a tlog holds;
* the in-process drivers -- the experiment tables, ``uwb-gain``, ``uwb-indoor``,
  ``solve``, the bench, the test kits -- call :func:`drive` with the world's events one
  instant at a time: it names the link each event travels on (:func:`link_of`) and, after
  an instant that opened an epoch (the UAV's GNSS epoch; without a GNSS receiver, its
  range), gives the simulator's lockstep word (``SimStatus`` WAITING on both links),
  exactly as ``coopnav-sim --clock lockstep`` does over UDP.

So a figure measured in-process is what the live app computes from the same events (a
seeded lockstep run gives the same numbers over UDP, in-process and in a replay:
``tests/integration/test_replay_live.py``, ``tests/unit/test_feed.py``).

With the UGV's role ``absent`` (:class:`~coopnav_mav.core.companion.CompanionConfig`) the
UGV's link is not listened to: its items and its radio's ranges (``anchor_ids``) never
reach the assembler, the companion or the record, and epochs close on the UAV's link alone.
Ranges to fixed anchors -- surveyed radios that are no UGV, indoors -- are the UAV's data
whatever the role; a UAV without a GNSS receiver (``NavConfig.use_gnss`` False) has its
ranges' instants as its epochs (:mod:`coopnav_mav.core.epochs`).

A failure of ``Companion.step`` on one input is counted (``companion_error``) and kept in
:attr:`CompanionFeed.last_error`, and the run goes on: a bug in the core must not take the
companion down (heartbeats, the UGV's supervision, the next epoch).  Pure: no socket, no
clock, no file."""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from coopnav_mav.core.companion import Companion, CompanionConfig, EpochEnd
from coopnav_mav.core.epochs import EpochAssembler, Release, vehicle_of
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.masks import Mask
from coopnav_mav.core.runrecord import RollingRecord
from coopnav_mav.core.types import Mission, SimStatus, Truth, UwbRange

TRUTH_KEPT = 8  # truths kept per vehicle for :meth:`CompanionFeed.truth_near`


def link_of(ev, vehicle: str = "uav") -> str:
    """The link an event travels on: ``"uav"`` for the UAV's own data and the UWB ranges (the
    UAV's radio reports them, RANGING_BEACON), the UGV's own name (``"ugv"``, ``"ugv2"``) for
    a UGV's."""
    if type(ev) is UwbRange:
        return "uav"
    v = vehicle_of(ev)
    return "uav" if v == vehicle else v


class CompanionFeed:
    """The companion, its epoch assembler and its record (module docstring).

    ``record`` False: keep no record (an experiment scoring its own way); ``frame`` and
    ``mask``: the record's local frame (default: at the first solution) and sky mask."""

    def __init__(
        self,
        config: CompanionConfig | None = None,
        *,
        record: bool = True,
        frame: LocalFrame | None = None,
        mask: Mask | None = None,
    ):
        self.companion = Companion(config)
        self.cfg = self.companion.cfg
        self.vehicle = self.cfg.nav.vehicle
        self.listens_ugv = self.cfg.ugv_role != "absent"
        self.ugv_links = self.cfg.ugvs if self.listens_ugv else ()
        self.ugv_anchors = frozenset(self.cfg.anchor_ids)  # the UGVs' radios
        self.asm = EpochAssembler(self.vehicle, with_ugv=self.listens_ugv, ugv_links=self.cfg.ugvs,
                                  use_gnss=self.cfg.nav.use_gnss)  # fmt: skip
        self.record = RollingRecord(frame, mask=mask) if record else None
        self.truth: dict[str, Truth] = {}  # the simulator's, by vehicle: to score and show
        # the last few, by vehicle: a lockstep simulator sends the next second's truth before
        # the epoch it belongs to closes, so the shown solution's own is the one before
        self.truth_recent: dict[str, deque[Truth]] = {}
        self.errors = 0
        self.last_error: str | None = None

    def push(self, link: str, item) -> None:
        """An event or a ``SimStatus`` from ``link`` ("uav" or a UGV's, :attr:`ugv_links`).  A
        ``Mission`` is no measurement of an instant: it goes to the companion as it comes."""
        if type(item) is Mission:
            self.step(item)
            if self.record is not None:
                self.record.add(item)
            return
        if not self.listens_ugv and (
            link != "uav" or (type(item) is UwbRange and item.anchor_id in self.ugv_anchors)
        ):
            return
        if link != "uav" and link not in self.ugv_links:
            return  # a UGV the companion does not know of
        self.asm.push(link, item)

    def releases(self, flush: bool = False) -> list[Release]:
        """What may be fed now (``flush``: everything held, epochs closed)."""
        return self.asm.flush() if flush else self.asm.pop()

    def step(self, item) -> list:
        """``Companion.step``, kept alive (module docstring)."""
        try:
            return self.companion.step(item)
        except Exception as exc:
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            return []

    def release(self, rel: Release) -> list | None:
        """Feed one release to the companion and the record; the outputs of its epoch's end
        (None when no epoch ends in it).  The record gets each event, then the end's
        outputs, then the epoch mark: the order its joins expect."""
        step, rec = self.step, self.record
        for ev in rel.events:
            if type(ev) is Truth:
                self.truth[ev.vehicle] = ev
                self.truth_recent.setdefault(ev.vehicle, deque(maxlen=TRUTH_KEPT)).append(ev)
            step(ev)
            if rec is not None:
                rec.add(ev)
        if rel.end is None:
            return None
        outs = step(rel.end)
        if rec is not None:
            for o in outs:
                rec.add(o)
            rec.epoch_done()
        return outs

    def truth_near(self, vehicle: str, t_gps_s: float) -> Truth | None:
        """Of the last few truths of ``vehicle``, the one nearest to ``t_gps_s`` (GPS s)."""
        kept = self.truth_recent.get(vehicle)
        if not kept:
            return None
        return min(kept, key=lambda tr: abs(tr.t_gps_s - t_gps_s))

    def rejected(self) -> Counter:
        """What the assembler and the companion dropped, by reason (the link's own
        rejections are the caller's)."""
        out: Counter = Counter(
            {k: v for k, v in self.asm.counters.items() if v and not k.startswith("closed")}
        )
        out.update(self.companion.rejected)
        if self.errors:
            out["companion_error"] = self.errors
        return out


# ----------------------------------------------------------------------------- in-process


@dataclass(frozen=True, slots=True, eq=False)
class FedEpoch:
    """One epoch's end as :func:`drive` yields it: the end, the companion's outputs for it
    (empty before the filter starts) and the events of the instant last pushed (the
    driver's own, the simulator's truth included: a driver scores its outputs on them)."""

    end: EpochEnd
    outputs: list
    events: Sequence


def instants(events: Iterable) -> Iterator[list]:
    """A stream in the world's order cut into one list per instant (what one
    ``World.step`` returns; a generated data set's ``events()`` is one flat stream)."""
    group: list = []
    t = None
    for ev in events:
        if group and ev.t_gps_s != t:
            yield group
            group = []
        t = ev.t_gps_s
        group.append(ev)
    if group:
        yield group


def drive(feed: CompanionFeed, instants: Iterable[Sequence]) -> Iterator[FedEpoch]:
    """Push each instant's events (in the world's order) into ``feed`` and yield every epoch
    the feed ends (module docstring).  After an instant that opened an epoch (the
    assembler's :attr:`~coopnav_mav.core.epochs.EpochAssembler.last_epoch`: the UAV's GNSS
    epoch, or without a receiver its range) the simulator's lockstep word goes on both
    links, so the epoch ends with that instant's events in and before the next instant's:
    the deterministic rule of a lockstep run.  ``instants`` is read lazily: a driver that
    commands its world on a yielded epoch's ``UgvGoto`` does so before the world steps on
    (as the UDP handshake makes it wait)."""
    vehicle, asm = feed.vehicle, feed.asm
    for events in instants:
        opened = asm.epochs_opened
        for ev in events:
            feed.push(link_of(ev, vehicle), ev)
        if asm.epochs_opened != opened:
            word = SimStatus(*asm.last_epoch, "lockstep", "waiting")
            feed.push("uav", word)
            for link in feed.ugv_links:
                feed.push(link, word)
        yield from _released(feed, feed.releases(), events)
    yield from _released(feed, feed.releases(flush=True), ())


def _released(feed: CompanionFeed, rels: list[Release], events: Sequence) -> Iterator[FedEpoch]:
    for rel in rels:
        outs = feed.release(rel)
        if rel.end is not None:
            yield FedEpoch(rel.end, outs or [], events)
