"""The record of one run, live or replayed: per-epoch arrays, and the run's summary.

:class:`RecordBuilder` takes every input event and every output of ``Companion.step``
(``builder.add(item)`` for each, in the order they happened; anything else is counted and
ignored) and :meth:`RecordBuilder.build` turns them into one frozen :class:`RunRecord` of
numpy arrays, one row per :class:`~coopnav_mav.core.types.NavSolution` (the epoch):

* the solution itself (ECEF and ENU position, ENU velocity, ENU covariance, PDOPs, UWB
  residual and test ratio, satellites used/gated, health);
* joined by ``epoch_seq`` (or, without one, to the latest solution): the epoch's
  :class:`PlannerStatus` (target, keep-out radius, predicted PDOP) and the command
  (:class:`UgvGoto` target, or a :class:`UgvHold`);
* joined by time: the UAV's :class:`Truth` nearest to the epoch within ``match_tol_s``
  (NaN without one), the UGV's latest :class:`VehicleState` and truth at or before it, the
  UWB range nearest to it, and the azimuth/elevation/C/N0 of the UAV receiver's latest
  :class:`GnssEpoch` seen from the solution's position.

ENU is about ``frame`` (the companion's local frame; by default the first solution's
position).  The error ``pos_enu_m - truth_pos_enu_m`` equals ``R^T (pos_ecef - truth_ecef)``
exactly (the frame is affine in ECEF).

:func:`run_summary` gives the summary of a run with exactly the keys of
``coopnav run --summary-json`` (:data:`SUMMARY_KEYS`), from a record and the
link's counters (:class:`RunCounters`): the live app and the replay share it.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from coopnav_mav.core import consistency, frames
from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.masks import Mask
from coopnav_mav.core.types import (
    GnssEpoch,
    NavSolution,
    PlannerStatus,
    Truth,
    UgvGoto,
    UgvHold,
    UwbRange,
    VehicleState,
)

MATCH_TOL_S = 0.05
"""An event belongs to an epoch when it is this close to the solution's time (the wire
carries microseconds; the simulator stamps truth, ranges and UGV states at the epoch)."""

SUMMARY_KEYS = (
    "duration_s",
    "strategy",
    "epochs",
    "epochs_with_solution",
    "availability",
    "rms_enu_m",
    "rms_3d_m",
    "nees_mean",
    "nees_band",
    "nees_ratio",
    "tail_low",
    "tail_high",
    "pdop_gnss_median",
    "pdop_gnss_no_fix",
    "pdop_aug_median",
    "pdop_aug_no_fix",
    "uwb_used",
    "uwb_rejected",
    "ugv_path_m",
    "keepout_radius_m",
    "keepout_violation_s",
    "ugv_min_distance_m",
    "waypoints_sent",
    "acks",
    "rejected",
    "messages_in",
    "messages_out",
)
"""The keys of a run's summary JSON, in order (``--summary-json``)."""


@dataclass(frozen=True, slots=True, eq=False)
class RunRecord:
    """One run, one row per epoch (K epochs, S satellites ever seen); arrays are read-only.

    Positions are metres in ENU about ``origin_lla`` (lat, lon in radians, ellipsoidal
    height in metres) unless named ``_ecef_``; NaN marks a value the run did not have
    (no truth, no UGV state yet, no range or no planner status at that epoch)."""

    origin_lla: tuple[float, float, float]
    t_gps_s: np.ndarray  # (K,)
    epoch_seq: np.ndarray  # (K,) int
    pos_ecef_m: np.ndarray  # (K, 3) the UAV's solution
    pos_enu_m: np.ndarray  # (K, 3)
    vel_enu_mps: np.ndarray  # (K, 3)
    pos_cov_enu_m2: np.ndarray  # (K, 3, 3)
    truth_pos_enu_m: np.ndarray  # (K, 3) NaN without truth
    pdop_gnss: np.ndarray  # (K,)
    pdop_aug: np.ndarray  # (K,)
    num_sats_used: np.ndarray  # (K,) int
    num_sats_gated: np.ndarray  # (K,) int
    health: np.ndarray  # (K,) int, NavHealth bits
    uwb_range_m: np.ndarray  # (K,) the epoch's measured range, NaN without one
    uwb_residual_m: np.ndarray  # (K,)
    uwb_test_ratio: np.ndarray  # (K,)
    ugv_pos_enu_m: np.ndarray  # (K, 3) the UGV's reported position (its own estimate)
    ugv_truth_enu_m: np.ndarray  # (K, 3)
    ugv_goto_enu_m: np.ndarray  # (K, 3) the waypoint commanded at this epoch, NaN if none
    ugv_hold: np.ndarray  # (K,) bool: a hold was commanded at this epoch
    planner_target_enu_m: np.ndarray  # (K, 3) the planner's target (NaN: none)
    predicted_pdop: np.ndarray  # (K,)
    keepout_radius_m: np.ndarray  # (K,) NaN without a planner status
    keepout_active: np.ndarray  # (K,) bool
    sat_ids: tuple[str, ...]  # (S,)
    sat_az_rad: np.ndarray  # (K, S) NaN where the satellite was not in that epoch
    sat_el_rad: np.ndarray  # (K, S)
    sat_cn0_dbhz: np.ndarray  # (K, S)
    strategy: str = ""  # the planner's, from its status ("" if it never reported)
    mask: Mask | None = None  # the sky mask, when the run knows it (for the sky plot)
    gotos: int = 0
    holds: int = 0
    uwb_ranges: int = 0
    items: Mapping[str, int] = field(default_factory=dict)  # everything added, by type

    @property
    def n_epochs(self) -> int:
        return len(self.t_gps_s)

    @property
    def frame(self) -> LocalFrame:
        return LocalFrame(*self.origin_lla)

    @property
    def has_truth(self) -> bool:
        return bool(np.isfinite(self.truth_pos_enu_m).all(axis=1).any())

    @property
    def error_enu_m(self) -> np.ndarray:
        """(K, 3) solution minus truth (NaN without truth)."""
        return self.pos_enu_m - self.truth_pos_enu_m

    @property
    def sigma_enu_m(self) -> np.ndarray:
        """(K, 3) the filter's 1-sigma per axis (square roots of the covariance diagonal)."""
        return np.sqrt(np.clip(np.diagonal(self.pos_cov_enu_m2, axis1=1, axis2=2), 0.0, None))


@dataclass(frozen=True, slots=True)
class RunCounters:
    """What the link knows about a run that the record does not.  ``None`` fields are
    taken from the record: ``waypoints_sent`` its goto count, ``uwb_used``/``uwb_rejected``
    its epochs flagged ``UWB_USED``/``UWB_REJECTED``, ``duration_s`` its span,
    ``strategy`` the planner's reported one, ``epochs`` (the epochs that ended, with a
    solution or not) its solutions."""

    messages_in: int = 0
    messages_out: int = 0
    acks: int = 0
    rejected: Mapping[str, int] = field(default_factory=dict)
    waypoints_sent: int | None = None
    uwb_used: int | None = None
    uwb_rejected: int | None = None
    duration_s: float | None = None
    strategy: str | None = None
    epochs: int | None = None
    keepout_radius_m: float | None = None  # the configured radius; None: no planned UGV


def keepout_radius_m(companion_cfg) -> float | None:
    """The keep-out radius a companion configuration holds a planned UGV to (None when
    its UGV is not planned: nothing to hold)."""
    if companion_cfg.ugv_role != "planned":
        return None
    return float(companion_cfg.planner.keepout_radius_m)


def keepout_figures(uav_true_enu_m, ugvs_true_enu_m, radius_m: float, epoch_s: float) -> dict:
    """The keep-out on the truth: per epoch the nearest UGV's true horizontal distance to
    the UAV's true position (``ugvs_true_enu_m`` ``(K, U, 3)``, NaN where a UGV or the UAV
    has no truth), its minimum and last value (``ugv_min_distance_m``,
    ``ugv_final_distance_m``; None without one) and ``keepout_violation_s``, the seconds
    (epochs times ``epoch_s``) it was below ``radius_m`` (0 with no radius)."""
    ugvs = np.asarray(ugvs_true_enu_m, dtype=float)
    uav = np.asarray(uav_true_enu_m, dtype=float)
    d = np.hypot(*(ugvs[..., :2] - uav[:, None, :2]).transpose(2, 0, 1))
    d = np.where(np.isfinite(d), d, np.inf).min(axis=1) if d.size else np.zeros(0)
    horiz = d[np.isfinite(d)]
    inside = int(np.count_nonzero(horiz < radius_m)) if radius_m > 0 else 0
    return {
        "ugv_min_distance_m": float(horiz.min()) if horiz.size else None,
        "ugv_final_distance_m": float(horiz[-1]) if horiz.size else None,
        "keepout_violation_s": inside * float(epoch_s),
    }


class RecordBuilder:
    """Accumulates a run's events and outputs (module docstring); :meth:`build` any time.

    ``frame``: the local frame of the ENU arrays (default: at the first solution).
    ``mask``: the sky mask to draw.  ``match_tol_s``: :data:`MATCH_TOL_S`."""

    def __init__(
        self,
        frame: LocalFrame | None = None,
        *,
        mask: Mask | None = None,
        match_tol_s: float = MATCH_TOL_S,
    ):
        self.frame = frame
        self.mask = mask
        self.match_tol_s = float(match_tol_s)
        self.counts: Counter = Counter()
        self._sols: list[NavSolution] = []
        self._row_of_seq: dict[int, int] = {}
        self._plan: dict[int, PlannerStatus] = {}  # row -> status
        self._cmd: dict[int, UgvGoto | UgvHold] = {}  # row -> command
        self._pending: dict[int, list] = {}  # epoch_seq -> items that came before its solution
        self._truth: dict[str, tuple[list[float], list[np.ndarray]]] = {
            "uav": ([], []),
            "ugv": ([], []),
        }
        self._ugv: tuple[list[float], list[np.ndarray]] = ([], [])
        self._uwb: tuple[list[float], list[float]] = ([], [])
        self._gnss: list[GnssEpoch] = []
        self._dispatch = {
            NavSolution: self._add_solution,
            PlannerStatus: self._add_joined,
            UgvGoto: self._add_joined,
            UgvHold: self._add_joined,
            Truth: self._add_truth,
            VehicleState: self._add_vehicle,
            GnssEpoch: self._add_gnss,
            UwbRange: self._add_uwb,
        }

    def add(self, item: object) -> None:
        """One input event or companion output; other types are counted and ignored."""
        self.counts[type(item).__name__] += 1
        handler = self._dispatch.get(type(item))
        if handler is not None:
            handler(item)

    def extend(self, items) -> None:
        for item in items:
            self.add(item)

    # ------------------------------------------------------------------ per type
    def _add_solution(self, s: NavSolution) -> None:
        row = len(self._sols)
        self._sols.append(s)
        if s.epoch_seq >= 0:
            self._row_of_seq[s.epoch_seq] = row
            for item in self._pending.pop(s.epoch_seq, ()):
                self._attach(row, item)

    def _add_joined(self, item: PlannerStatus | UgvGoto | UgvHold) -> None:
        seq = item.epoch_seq
        if seq >= 0 and seq in self._row_of_seq:
            self._attach(self._row_of_seq[seq], item)
        elif seq >= 0:
            self._pending.setdefault(seq, []).append(item)
        elif self._sols:
            self._attach(len(self._sols) - 1, item)
        else:
            self.counts["unmatched"] += 1

    def _attach(self, row: int, item) -> None:
        if isinstance(item, PlannerStatus):
            self._plan[row] = item
        else:
            self._cmd[row] = item

    def _add_truth(self, t: Truth) -> None:
        ts, ps = self._truth.setdefault(t.vehicle, ([], []))
        ts.append(t.t_gps_s)
        ps.append(np.asarray(t.pos_ecef_m, dtype=float))

    def _add_vehicle(self, v: VehicleState) -> None:
        if v.vehicle == "ugv":
            self._ugv[0].append(v.t_gps_s)
            self._ugv[1].append(np.asarray(v.pos_ecef_m, dtype=float))

    def _add_gnss(self, e: GnssEpoch) -> None:
        if e.vehicle == "uav":
            self._gnss.append(e)

    def _add_uwb(self, u: UwbRange) -> None:
        self._uwb[0].append(u.t_gps_s)
        self._uwb[1].append(float(u.range_m))

    # ------------------------------------------------------------------ build
    def build(self) -> RunRecord:
        """The record of everything added so far."""
        sols = self._sols
        K = len(sols)
        t = np.array([s.t_gps_s for s in sols], dtype=float)
        pos = np.array([s.pos_ecef_m for s in sols], dtype=float).reshape(K, 3)
        frame = self.frame
        if frame is None:
            frame = LocalFrame.at_ecef(pos[0]) if K else LocalFrame(math.nan, math.nan, math.nan)
        enu = frame.ecef2enu
        nan3 = np.full((K, 3), np.nan)
        tol = self.match_tol_s

        def column(attr: str, dtype=float) -> np.ndarray:
            return np.array([getattr(s, attr) for s in sols], dtype=dtype)

        def joined(src: tuple[list, list], latest: bool, width: int) -> np.ndarray:
            """The source's value matched to each epoch (NaN where none matches)."""
            ts, vs = _sorted(src)
            idx = _match(ts, t, tol, latest)
            out = np.full((K, width), np.nan)
            ok = idx >= 0
            out[ok] = vs.reshape(len(ts), width)[idx[ok]]
            return out

        def joined_enu(src: tuple[list, list], latest: bool) -> np.ndarray:
            out = joined(src, latest, 3)
            ok = np.isfinite(out).all(axis=1)
            out[ok] = enu(out[ok])
            return out

        uwb_range = joined(self._uwb, False, 1)[:, 0]

        plan_target, goto = nan3.copy(), nan3.copy()
        keepout = np.full(K, np.nan)
        predicted = np.full(K, np.nan)
        active = np.zeros(K, dtype=bool)
        hold = np.zeros(K, dtype=bool)
        strategy = ""
        for row, p in sorted(self._plan.items()):
            if p.target_pos_ecef_m is not None:
                plan_target[row] = enu(p.target_pos_ecef_m)
            keepout[row] = p.keepout_radius_m
            predicted[row] = p.predicted_pdop
            active[row] = p.keepout_active
            strategy = p.strategy
        for row, c in self._cmd.items():
            if isinstance(c, UgvGoto):
                goto[row] = enu(c.target_pos_ecef_m)
            else:
                hold[row] = True
        sat_ids, az, el, cn0 = self._sky(t, pos, tol)
        cov = np.array([s.pos_cov_enu_m2 for s in sols], dtype=float).reshape(K, 3, 3)
        vel = np.array([s.vel_ecef_mps for s in sols], dtype=float).reshape(K, 3)
        rec = RunRecord(
            origin_lla=(frame.lat0_rad, frame.lon0_rad, frame.h0_m),
            t_gps_s=t,
            epoch_seq=column("epoch_seq", np.int64),
            pos_ecef_m=pos,
            pos_enu_m=enu(pos) if K else nan3,
            vel_enu_mps=frame.vec_ecef2enu(vel) if K else nan3,
            pos_cov_enu_m2=cov,
            truth_pos_enu_m=joined_enu(self._truth["uav"], latest=False),
            pdop_gnss=column("pdop_gnss"),
            pdop_aug=column("pdop_aug"),
            num_sats_used=column("num_sats_used", np.int64),
            num_sats_gated=column("num_sats_gated", np.int64),
            health=np.array([int(s.health) for s in sols], dtype=np.int64),
            uwb_range_m=uwb_range,
            uwb_residual_m=column("uwb_residual_m"),
            uwb_test_ratio=column("uwb_test_ratio"),
            ugv_pos_enu_m=joined_enu(self._ugv, latest=True),
            ugv_truth_enu_m=joined_enu(self._truth["ugv"], latest=True),
            ugv_goto_enu_m=goto,
            ugv_hold=hold,
            planner_target_enu_m=plan_target,
            predicted_pdop=predicted,
            keepout_radius_m=keepout,
            keepout_active=active,
            sat_ids=sat_ids,
            sat_az_rad=az,
            sat_el_rad=el,
            sat_cn0_dbhz=cn0,
            strategy=strategy,
            mask=self.mask,
            gotos=sum(isinstance(c, UgvGoto) for c in self._cmd.values()),
            holds=sum(isinstance(c, UgvHold) for c in self._cmd.values()),
            uwb_ranges=len(self._uwb[0]),
            items=dict(self.counts),
        )
        for name in rec.__slots__:
            v = getattr(rec, name)
            if isinstance(v, np.ndarray):
                v.setflags(write=False)
        return rec

    def _sky(self, t: np.ndarray, pos: np.ndarray, tol: float):
        """Satellites of the UAV's latest GNSS epoch at or before each solution, seen from
        the solution: (ids, az, el, C/N0), each (K, S)."""
        K = len(t)
        gnss = sorted(self._gnss, key=lambda e: e.t_gps_s)
        idx = _match(np.array([e.t_gps_s for e in gnss], dtype=float), t, tol, True)
        ids = tuple(sorted({s for i in set(idx[idx >= 0].tolist()) for s in gnss[i].sat_ids}))
        col = {s: j for j, s in enumerate(ids)}
        az = np.full((K, len(ids)), np.nan)
        el = az.copy()
        cn0 = az.copy()
        for k in np.flatnonzero(idx >= 0):
            e = gnss[idx[k]]
            if e.n == 0 or not np.isfinite(pos[k]).all():
                continue
            cols = [col[s] for s in e.sat_ids]
            a, b, _ = frames.azel(e.sat_pos_ecef_m, pos[k])
            az[k, cols], el[k, cols], cn0[k, cols] = a, b, e.cn0_dbhz
        return ids, az, el, cn0


def _sorted(src: tuple[list, list]) -> tuple[np.ndarray, np.ndarray]:
    """A (times, values) series as arrays in time order (stable: equal times keep order)."""
    ts = np.array(src[0], dtype=float)
    vs = np.array(src[1], dtype=float)
    order = np.argsort(ts, kind="stable")
    return ts[order], vs[order]


def _match(t_src: np.ndarray, t_query: np.ndarray, tol_s: float, latest: bool) -> np.ndarray:
    """Index into ``t_src`` (non-decreasing) for each query time, -1 for none: ``latest``,
    the last source at or before ``t + tol_s``; otherwise the nearest within ``tol_s``."""
    out = np.full(len(t_query), -1, dtype=np.int64)
    if len(t_src) == 0 or len(t_query) == 0:
        return out
    if latest:
        i = np.searchsorted(t_src, t_query + tol_s, side="right") - 1
        return np.where(i >= 0, i, -1)
    hi = np.clip(np.searchsorted(t_src, t_query), 0, len(t_src) - 1)
    lo = np.clip(hi - 1, 0, len(t_src) - 1)
    best = np.where(np.abs(t_src[lo] - t_query) <= np.abs(t_src[hi] - t_query), lo, hi)
    return np.where(np.abs(t_src[best] - t_query) <= tol_s, best, -1)


SKY_FIELDS = ("sat_az_rad", "sat_el_rad", "sat_cn0_dbhz")


def concat_records(records: Sequence[RunRecord]) -> RunRecord:
    """One record of consecutive parts of a run, each built in the same local frame (the
    live app builds a part every so many epochs, so that what it holds stays arrays, not
    objects: its memory is flat over a long flight).  Per-epoch arrays are joined; the sky
    arrays over the union of the parts' satellites (NaN where a part did not see one);
    the counts summed; origin and mask from the first part, strategy from the last that
    has one."""
    if not records:
        raise ValueError("concat_records: no records")
    if len(records) == 1:
        return records[0]
    first = records[0]
    ids = tuple(sorted({s for r in records for s in r.sat_ids}))
    col = {s: j for j, s in enumerate(ids)}
    kw: dict = {}
    for f in fields(RunRecord):
        name = f.name
        v0 = getattr(first, name)
        if name in SKY_FIELDS:
            parts = []
            for r in records:
                a = np.full((r.n_epochs, len(ids)), np.nan)
                a[:, [col[s] for s in r.sat_ids]] = getattr(r, name)
                parts.append(a)
            kw[name] = np.concatenate(parts, axis=0)
        elif isinstance(v0, np.ndarray):
            kw[name] = np.concatenate([getattr(r, name) for r in records], axis=0)
        elif name in ("gotos", "holds", "uwb_ranges"):
            kw[name] = sum(getattr(r, name) for r in records)
        elif name == "items":
            kw[name] = dict(sum((Counter(r.items) for r in records), Counter()))
        elif name == "strategy":
            kw[name] = next((r.strategy for r in reversed(records) if r.strategy), "")
        else:  # origin_lla, mask
            kw[name] = v0
    kw["sat_ids"] = ids
    rec = RunRecord(**kw)
    for name in rec.__slots__:
        v = getattr(rec, name)
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    return rec


# ------------------------------------------------------------------ the live run's record

CHUNK_EPOCHS = 60
MERGE_PARTS = 16  # then the parts are joined into one (fewer, larger arrays)


class RollingRecord:
    """The live run's record, kept in parts so that a long flight holds arrays, not objects.

    A :class:`RecordBuilder` keeps every event and output it is given until it builds (each
    GNSS epoch with its arrays, each solution...: some 20 MB an hour of flight); this builds
    a part every :data:`CHUNK_EPOCHS` solutions (the per-epoch arrays of a
    :class:`RunRecord`, a few hundred bytes an epoch) and starts a new builder in the same
    local frame, joining the parts every :data:`MERGE_PARTS`.  The parts are cut between
    epochs, after each epoch's outputs, so every join the builder makes (truth, UGV state,
    range, planner status and command to their epoch) stays inside one part.

    ``add`` every event and output as a RecordBuilder takes them; ``epoch_done`` after
    each epoch's outputs; ``build`` any time.  ``frame`` and ``mask`` as RecordBuilder's."""

    def __init__(
        self,
        frame: LocalFrame | None = None,
        *,
        mask: Mask | None = None,
        chunk_epochs: int = CHUNK_EPOCHS,
        merge_parts: int = MERGE_PARTS,
    ):
        self.chunk_epochs = int(chunk_epochs)
        self.merge_parts = int(merge_parts)
        self._mask = mask
        self._builder = RecordBuilder(frame, mask=mask)
        self._parts: list[RunRecord] = []
        self._frame = frame
        self._n = 0

    def add(self, item) -> None:
        self._builder.add(item)
        if type(item) is NavSolution:
            self._n += 1

    def epoch_done(self) -> None:
        if self._n < self.chunk_epochs:
            return
        part = self._builder.build()
        self._parts.append(part)
        if self._frame is None:
            self._frame = part.frame  # every later part in the first one's frame
        if len(self._parts) >= self.merge_parts:
            self._parts = [concat_records(self._parts)]
        self._builder = RecordBuilder(self._frame, mask=self._mask)
        self._n = 0

    @property
    def parts(self) -> int:
        """Parts held now (after merges)."""
        return len(self._parts)

    def build(self) -> RunRecord:
        return concat_records([*self._parts, self._builder.build()])


# ----------------------------------------------------------------------------- summary


def finite_or_none(x: float) -> float | None:
    """``x`` as a float, or None (a JSON null) when it is NaN or infinite."""
    return float(x) if math.isfinite(x) else None


PATH_DEADBAND_M = 1.0
"""A reported track's step counts toward its length once it is this far from the last
point counted: a parked UGV's reported fix jitters by centimetres every epoch."""


def path_length_m(track_m: np.ndarray, deadband_m: float = PATH_DEADBAND_M) -> float:
    """Length of a reported track ``(N, k)`` (rows with a NaN skipped), measured like an
    odometer with a deadband: a point counts once it lies ``deadband_m`` or more from the
    last point counted, and the last point closes the track.  Summed epoch by epoch, a
    parked UGV's 8 cm of jitter each epoch would read 20 m over four minutes; a driving
    one loses at most ``deadband_m`` per turn of its path.  ``deadband_m = 0``: the sum of
    every step (a simulator's true track)."""
    pts = np.asarray(track_m, dtype=float)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 2:
        return 0.0
    if deadband_m <= 0.0:  # a true track: every step
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    total, last = 0.0, pts[0]
    for p in pts[1:]:  # once per run, a few hundred epochs: no hot path
        d = float(np.linalg.norm(p - last))
        if d >= deadband_m:
            total += d
            last = p
    return total + float(np.linalg.norm(pts[-1] - last))


def run_summary(record: RunRecord, counters: RunCounters | None = None) -> dict:
    """The run's summary, JSON-ready, with exactly :data:`SUMMARY_KEYS` in that order.

    * ``epochs`` (every epoch that ended), ``epochs_with_solution`` and their ratio
      ``availability``: what every figure below is taken over;
    * ``rms_enu_m`` [E, N, U] and ``rms_3d_m`` over the epochs with a solution and truth;
      null without;
    * the two-sided consistency over those epochs (:mod:`coopnav_mav.core.consistency`):
      ``nees_mean`` with ``nees_band`` (one run's two-sided 95 % band), ``nees_ratio``,
      ``tail_low``, ``tail_high``; null without truth;
    * ``pdop_*_median`` over every epoch with a solution, an epoch without a fix (an
      infinite PDOP: fewer than four satellites) included, and beside each the share of
      those epochs without a fix (``pdop_*_no_fix``); a median that is itself "no fix"
      (more than half the epochs) is null, as is one without epochs;
    * ``keepout_radius_m`` (the counters', None without a planned UGV),
      ``keepout_violation_s`` and ``ugv_min_distance_m``: the keep-out on the truth
      (:func:`keepout_figures`; null without the UGV's and the UAV's truth);
    * ``ugv_path_m``: the horizontal length of the UGV's reported track
      (:func:`path_length_m`, a 1 m deadband against its jitter);
    * the rest from ``counters`` (:class:`RunCounters`, whose ``None`` fields fall back to
      the record)."""
    c = counters if counters is not None else RunCounters()
    r = record
    err = r.error_enu_m
    ok = np.isfinite(err).all(axis=1)
    if ok.any():
        ms = np.mean(err[ok] ** 2, axis=0)
        rms_enu = [float(v) for v in np.sqrt(ms)]
        rms_3d = float(np.sqrt(ms.sum()))
    else:
        rms_enu, rms_3d = None, None
    fig = {"nees_mean": None, "nees_ratio": None, "tail_low": None, "tail_high": None}
    if ok.any():
        e, P = err[ok], r.pos_cov_enu_m2[ok]
        try:
            nees = np.einsum("ki,ki->k", e, np.linalg.solve(P, e[..., None])[..., 0])
        except np.linalg.LinAlgError:  # a singular covariance somewhere: one at a time
            nees = np.array([_nees(ei, Pi) for ei, Pi in zip(e, P, strict=True)])
        fig = consistency.run_figures(e, np.trace(P, axis1=1, axis2=2), nees)
    path = path_length_m(r.ugv_pos_enu_m[:, :2])
    if c.duration_s is not None:
        duration = float(c.duration_s)
    else:
        duration = float(r.t_gps_s[-1] - r.t_gps_s[0]) if r.n_epochs > 1 else 0.0
    health = r.health
    epochs = int(c.epochs) if c.epochs is not None else r.n_epochs
    epoch_s = float(np.median(np.diff(r.t_gps_s))) if r.n_epochs > 1 else 1.0
    radius = c.keepout_radius_m
    keep = keepout_figures(r.truth_pos_enu_m, r.ugv_truth_enu_m[:, None, :], radius or 0.0,
                           epoch_s)  # fmt: skip
    out = {
        "duration_s": duration,
        "strategy": c.strategy if c.strategy is not None else (r.strategy or None),
        "epochs": epochs,
        "epochs_with_solution": r.n_epochs,
        "availability": r.n_epochs / epochs if epochs else None,
        "rms_enu_m": rms_enu,
        "rms_3d_m": rms_3d,
        "nees_mean": fig["nees_mean"],
        "nees_band": list(consistency.anees_band(1)),
        "nees_ratio": fig["nees_ratio"],
        "tail_low": fig["tail_low"],
        "tail_high": fig["tail_high"],
        "pdop_gnss_median": median_all(r.pdop_gnss),
        "pdop_gnss_no_fix": no_fix_share(r.pdop_gnss),
        "pdop_aug_median": median_all(r.pdop_aug),
        "pdop_aug_no_fix": no_fix_share(r.pdop_aug),
        "uwb_used": int(c.uwb_used)
        if c.uwb_used is not None
        else int(np.count_nonzero(health & NavHealth.UWB_USED)),
        "uwb_rejected": int(c.uwb_rejected)
        if c.uwb_rejected is not None
        else int(np.count_nonzero(health & NavHealth.UWB_REJECTED)),
        "ugv_path_m": path,
        "keepout_radius_m": radius,
        "keepout_violation_s": keep["keepout_violation_s"] if radius is not None else None,
        "ugv_min_distance_m": keep["ugv_min_distance_m"],
        "waypoints_sent": int(c.waypoints_sent) if c.waypoints_sent is not None else r.gotos,
        "acks": int(c.acks),
        "rejected": {str(k): int(v) for k, v in sorted(c.rejected.items())},
        "messages_in": int(c.messages_in),
        "messages_out": int(c.messages_out),
    }
    assert tuple(out) == SUMMARY_KEYS
    return out


def _nees(e: np.ndarray, P: np.ndarray) -> float:
    try:
        return float(e @ np.linalg.solve(P, e))
    except np.linalg.LinAlgError:
        return math.inf


def median_finite(x: np.ndarray) -> float | None:
    """The median of the finite entries of ``x``; None when there are none (a JSON null)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else None


def median_all(pdop: np.ndarray) -> float | None:
    """The median PDOP over every epoch that has one, an infinite one (no fix) included:
    None when there is none or when the median itself is infinite (a JSON null; the
    share of epochs without a fix, :func:`no_fix_share`, says which)."""
    x = np.asarray(pdop, dtype=float)
    x = x[~np.isnan(x)]
    return finite_or_none(float(np.median(x))) if x.size else None


def no_fix_share(pdop: np.ndarray) -> float | None:
    """The share of the epochs with a PDOP whose PDOP is infinite (no fix: fewer than four
    satellites); None without epochs."""
    x = np.asarray(pdop, dtype=float)
    x = x[~np.isnan(x)]
    return float(np.mean(np.isinf(x))) if x.size else None


def solution_error(sol: NavSolution, truth_pos_ecef_m: np.ndarray) -> tuple[np.ndarray, float]:
    """``(e_enu_m, nees)`` of a solution against the true position: the error truth minus
    solution in the ENU frame *at the solution* -- the frame of its ``pos_cov_enu_m2`` -- and
    the 3-dof NEES ``e^T P^-1 e`` (inf when ``P`` is singular).  One rule for every table."""
    pos = np.asarray(sol.pos_ecef_m, dtype=float)
    lat, lon, _ = frames.ecef2lla(pos)
    e = frames.R_enu2ecef(float(lat), float(lon)).T @ (np.asarray(truth_pos_ecef_m, float) - pos)
    return e, _nees(e, np.asarray(sol.pos_cov_enu_m2, dtype=float))
