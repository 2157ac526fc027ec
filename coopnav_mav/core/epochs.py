"""The end of each epoch, and the order in which events reach the companion.

The UAV's and the UGV's data of one GNSS epoch travel on two links and arrive interleaved
(the simulator even sends the UAV's UWB range before the UGV's own epoch, and a range is
fused against the anchor's GNSS of its instant).  :class:`EpochAssembler` holds them and
releases them in the order the world made them:

* key ``(bucket, rank)``: the time in :data:`BUCKET_S` buckets -- one instant's stamps
  differ on the wire by up to a millisecond (GLOBAL_POSITION_INT and ATTITUDE carry
  ``time_boot_ms``; HIL_SENSOR microseconds), IMU samples are 10 ms apart -- then
  :func:`rank`, the simulator's order within an epoch (IMU; the UAV's truth, attitude,
  epoch and fix; the UGV's truth, epoch, fix and state; the UWB range), which is also the
  order physics allows; equal keys keep their arrival order;
* an event is released once the UAV link has moved past its bucket, except the events of
  an open *epoch instant* (opened by the UAV receiver's GnssEpoch -- without a GNSS
  receiver, ``use_gnss`` False, by a range on the UAV's link, the epochs numbered from 0
  -- or, lockstep, by COOPNAV_SIM_STATUS(WAITING)), which go as soon as nothing can still
  come before them:
  the UAV's own (ranks up to its fix, which arrive in order on their link) as they come,
  the UGV's and the range once the UAV has sent its range or moved on and the UGV its
  state of the instant -- so the epoch's measurements are fused before its end, and the
  end itself (planning, answering) is all that waits for the closing rule below;
* an event of a bucket already closed, or behind what was already released of its
  instant, is dropped (``stale``: time going backwards, a late reordered datagram; another
  anchor's range of an open instant is not behind the first), and so is a second event of
  the same kind, vehicle, anchor and bucket (``duplicate``); the decoder already drops IMU
  samples that do not move forward.

When an epoch instant closes (its :class:`~coopnav_mav.core.companion.EpochEnd`):

* lockstep (latched by the first WAITING): when WAITING(k) has been seen on both links --
  the handshake's rule, which makes the run deterministic; answering ``k`` closes every
  earlier instant too;
* realtime: when both links have moved past it (a later UAV item; the UGV's state of the
  instant or a later UGV item), or the UAV's data run ``data_deadline_s`` past it (the
  deadline: a lost UGV link, a range that never came), or :meth:`flush` (a lost UAV link).

Pure: the caller passes the wall time where a rule needs one; no clock is read here.
"""

from __future__ import annotations

import typing
from collections import Counter
from dataclasses import dataclass, field

from coopnav_mav.core.companion import EpochEnd
from coopnav_mav.core.types import (
    AttitudeReport,
    Event,
    GnssEpoch,
    ImuSample,
    SimStatus,
    StandaloneFix,
    Truth,
    UwbRange,
    VehicleState,
)

BUCKET_S = 0.005
DATA_DEADLINE_S = 0.25
"""Realtime: an epoch closes at the latest when the UAV's data run this far past it."""

EVENT_TYPES = typing.get_args(Event)
"""What the companion takes, the core's :data:`~coopnav_mav.core.types.Event` (everything
else a link decodes is the app's business)."""

_OWN_RANK = {Truth: 1, AttitudeReport: 2, GnssEpoch: 3, StandaloneFix: 4}
_OTHER_RANK = {Truth: 5, AttitudeReport: 5, GnssEpoch: 6, StandaloneFix: 7}


def vehicle_of(ev) -> str:
    v = getattr(ev, "vehicle", None)
    return v if v is not None else getattr(ev, "vehicle", "")


def rank(ev, vehicle: str = "uav") -> int:
    """Position of an event within its instant, in the simulator's (and physics') order."""
    tp = type(ev)
    if tp is ImuSample:
        return 0
    if tp is VehicleState:
        return 8
    if tp is UwbRange:
        return 9
    table = _OWN_RANK if vehicle_of(ev) == vehicle else _OTHER_RANK
    return table.get(tp, 5)


def bucket(t_gps_s: float, bucket_s: float = BUCKET_S) -> int:
    return round(t_gps_s / bucket_s)


UAV_PREFIX_RANK = 4
"""The highest rank the UAV's own epoch items have (its fix); the UGV's start above it."""
LAST_RANK = 9
PRUNE_AT = 4096  # bookkeeping kept for buckets no epoch will close (an autopilot's ATTITUDE)


@dataclass(slots=True)
class _Instant:
    t_gps_s: float
    seq: int | None = None
    has_epoch: bool = False
    ugv_done: set = field(default_factory=set)  # the UGVs whose state of it has arrived
    uav_done: bool = False  # lockstep: the UAV link's WAITING for it has arrived
    released: int = -1  # the highest rank released so far


@dataclass(slots=True)
class Release:
    """Events to feed now, in order, then the epoch's end (None: no epoch ends here)."""

    events: list = field(default_factory=list)
    end: EpochEnd | None = None


class EpochAssembler:
    """Both links' events -> ordered releases with epoch ends (module docstring).

    ``push(link, item)`` with ``link`` "uav" or "ugv" and ``item`` a core event or a
    :class:`SimStatus`; :meth:`pop` gives what may be fed now.  ``ugv_links``: the UGVs'
    links, each named as its vehicle (``("ugv",)``; two UGVs ``("ugv", "ugv2")``: an
    instant waits for each one's state, lockstep for each one's WAITING); ``with_ugv``
    False: none (the UGV's role ``absent``), the rules are met by the UAV's link alone.
    ``use_gnss`` False: the UAV has no GNSS receiver and its ranges' instants are its
    epochs.  ``counters`` counts ``stale`` and ``duplicate`` drops and the epochs closed by
    each rule; :attr:`epochs_opened` the epoch instants the events opened, the last one's
    ``(t_gps_s, epoch_seq)`` in :attr:`last_epoch` (what an in-process driver answers in
    lockstep, :func:`coopnav_mav.core.feed.drive`)."""

    def __init__(
        self,
        vehicle: str = "uav",
        *,
        with_ugv: bool = True,
        ugv_links: tuple[str, ...] = ("ugv",),
        bucket_s: float = BUCKET_S,
        data_deadline_s: float = DATA_DEADLINE_S,
        use_gnss: bool = True,
    ):
        self.vehicle = vehicle
        self.use_gnss = bool(use_gnss)
        self.epochs_opened = 0
        self.last_epoch: tuple[float, int] | None = None
        self.with_ugv = bool(with_ugv)
        self.ugv_links = tuple(ugv_links) if with_ugv else ()
        self.bucket_s = float(bucket_s)
        self.data_deadline_s = float(data_deadline_s)
        self.lockstep = False
        self.finished = False
        self.counters: Counter[str] = Counter()
        self.waiting = {"uav": -1, **dict.fromkeys(ugv_links, -1)}
        self._held: list[tuple[int, int, int, object]] = []  # (bucket, rank, n, event)
        self._n = 0
        self._open: dict[int, _Instant] = {}
        self._closed = -(2**62)  # the last bucket closed
        self._seen: set[tuple] = set()
        self._uav_b = -(2**62)  # the latest bucket seen on each link
        self._ugv_b = dict.fromkeys(self.ugv_links, -(2**62))
        self._uav_t = float("-inf")
        self._uav_rank: dict[int, int] = {}  # bucket -> highest rank seen there on the UAV link

    @property
    def held(self) -> int:
        return len(self._held)

    # ------------------------------------------------------------------ input
    def push(self, link: str, item) -> None:
        if isinstance(item, SimStatus):
            self._status(link, item)
            return
        if not isinstance(item, EVENT_TYPES):
            return
        b = bucket(item.t_gps_s, self.bucket_s)
        if b <= self._closed:
            self.counters["stale"] += 1
            return
        r = rank(item, self.vehicle)
        tp = type(item)
        key = None
        if tp is not ImuSample:
            key = (tp, vehicle_of(item), getattr(item, "anchor_id", 0), b)
            if key in self._seen:
                self.counters["duplicate"] += 1
                return
        inst = self._open.get(b)
        # behind what the companion already has (another anchor's range of the instant is
        # not: ranges, the last rank, have no order among them)
        if inst is not None and (r < inst.released or (r == inst.released and tp is not UwbRange)):
            self.counters["stale"] += 1
            return
        if key is not None:
            self._seen.add(key)
            if tp is GnssEpoch and item.vehicle == self.vehicle:
                self._epoch_instant(b, item.t_gps_s, int(item.epoch_seq))
            elif tp is UwbRange and not self.use_gnss and link == "uav":
                self._epoch_instant(b, item.t_gps_s, self.epochs_opened)
            elif tp is VehicleState and item.vehicle != self.vehicle and b in self._open:
                self._open[b].ugv_done.add(item.vehicle)
        if link == "uav":
            self._uav_b = max(self._uav_b, b)
            self._uav_t = max(self._uav_t, item.t_gps_s)
            if r > self._uav_rank.get(b, 0):  # (IMU samples, rank 0, are not kept)
                self._uav_rank[b] = r
        elif link in self._ugv_b:
            self._ugv_b[link] = max(self._ugv_b[link], b)
        self._held.append((b, r, self._n, item))
        self._n += 1

    def _instant(self, b: int, t_gps_s: float) -> _Instant:
        inst = self._open.get(b)
        if inst is None:
            inst = _Instant(t_gps_s)
            # the UGVs' states of this instant may have come first
            inst.ugv_done = {
                e.vehicle
                for hb, _r, _n, e in self._held
                if type(e) is VehicleState and e.vehicle != self.vehicle and hb == b
            }
            self._open[b] = inst
        return inst

    def _epoch_instant(self, b: int, t_gps_s: float, seq: int) -> None:
        """The instant of bucket ``b`` holds the UAV's epoch (``seq`` unless the
        handshake numbered it first)."""
        inst = self._instant(b, t_gps_s)
        opened = not inst.has_epoch
        inst.t_gps_s, inst.has_epoch = t_gps_s, True
        if inst.seq is None:
            inst.seq = seq
        if opened:
            self.epochs_opened += 1
            self.last_epoch = (inst.t_gps_s, inst.seq)

    def _status(self, link: str, st: SimStatus) -> None:
        if st.state == "finished":
            self.finished = True
            return
        if st.state != "waiting":
            return
        self.lockstep = True
        k = int(st.epoch_seq)
        self.waiting[link] = max(self.waiting.get(link, -1), k)
        b = bucket(st.t_gps_s, self.bucket_s)
        if b > self._closed:
            inst = self._instant(b, st.t_gps_s)
            inst.seq = k  # the handshake's number for this instant
            if link == "uav":
                inst.uav_done = True  # the last of the instant on the UAV link

    # ------------------------------------------------------------------ output
    def pop(self) -> list[Release]:
        """What may be fed now: releases in order (each ends an epoch or not)."""
        out: list[Release] = []
        if self.lockstep:
            done = [b for b, i in self._open.items() if i.seq is not None and self._answered(i.seq)]
            if done:
                last = max(done)
                for b in sorted(x for x in self._open if x <= last):
                    out.append(self._close(b, "lockstep"))
        else:
            for b in sorted(self._open):
                reason = self._realtime_close(b)
                if reason is None:
                    break
                out.append(self._close(b, reason))
        if self._open:
            b0 = min(self._open)
            inst = self._open[b0]
            ready = self._ready_rank(b0, inst)
            rel = self._take(lambda hb, r: hb < b0 or (hb == b0 and r <= ready))
            inst.released = max(inst.released, ready)
        else:
            limit = self._uav_b
            rel = self._take(lambda hb, r: hb < limit)
            if len(self._seen) + len(self._uav_rank) > PRUNE_AT:  # no epochs for a while
                self._seen = {k for k in self._seen if k[-1] >= limit}
                self._uav_rank = {k: v for k, v in self._uav_rank.items() if k >= limit}
        if rel:
            out.append(Release(rel))
        return out

    def _ready_rank(self, b: int, inst: _Instant) -> int:
        """The highest rank of instant ``b`` that nothing can still come before."""
        uav = self._uav_rank.get(b, -1)
        uav_past = uav > UAV_PREFIX_RANK or inst.uav_done or self._uav_b > b
        if uav_past and all(v in inst.ugv_done or self._ugv_b[v] > b for v in self.ugv_links):
            return LAST_RANK
        return min(uav, UAV_PREFIX_RANK)

    def flush(self) -> list[Release]:
        """Release everything now (a lost UAV link: nothing more will order it)."""
        out = [self._close(b, "deadline") for b in sorted(self._open)]
        rel = self._take(lambda hb, r: True)
        if rel:
            out.append(Release(rel))
        return out

    def _answered(self, k: int) -> bool:
        return self.waiting["uav"] >= k and all(self.waiting[v] >= k for v in self.ugv_links)

    def _realtime_close(self, b: int) -> str | None:
        inst = self._open[b]
        if self._ready_rank(b, inst) == LAST_RANK and self._uav_b > b:
            return "complete"
        if self._uav_t > inst.t_gps_s + self.data_deadline_s:
            return "deadline"
        return None

    def _close(self, b: int, reason: str) -> Release:
        inst = self._open.pop(b)
        self._closed = max(self._closed, b)
        self._seen = {k for k in self._seen if k[-1] > b}
        self._uav_rank = {k: v for k, v in self._uav_rank.items() if k > b}
        events = self._take(lambda hb, r: hb <= b)
        end = None
        if inst.seq is not None and (inst.has_epoch or reason == "lockstep"):
            end = EpochEnd(inst.t_gps_s, inst.seq, reason)
            self.counters[f"closed_{reason}"] += 1
        return Release(events, end)

    def _take(self, pred) -> list:
        take, keep = [], []
        for h in self._held:  # one pass: the test runs once per held item
            (take if pred(h[0], h[1]) else keep).append(h)
        if not take:
            return []
        self._held = keep
        take.sort(key=_order)
        return [h[3] for h in take]


def _order(h: tuple) -> tuple:
    return h[0], h[1], h[2]
