"""The UAV's navigation filter: tightly coupled GNSS/INS with UWB ranges (paper sec. 3.1-3.2).

Error-state EKF with closed-loop feedback (every update corrects the nominal and the error
state returns to zero).  This module is the orchestrator: it dispatches events in time
order (:meth:`Navigator.on_event`), starts the filter when the start-up has what it needs
(:class:`~coopnav_mav.core.nav.startup.StartUp`: the first UAV epoch with its instant's
ranges -- three satellites and a range are enough -- or, without a GNSS receiver, the
UAV's own fix) and reports: :meth:`Navigator.snapshot`, a copy of everything a planner, an
app or a dashboard reads, and :meth:`Navigator.geometry_enu`, the satellite geometry for
the planner.  The reported solution is computed once per change of the filter, however
often it is read.

The pieces (start-up, hypotheses, motion, GNSS and UWB fusion, the anchor, the range's
sphere, the snapshot) are in :mod:`coopnav_mav.core.nav`; every sensor event runs, per
hypothesis, through one path: the motion to the event's time, then its update
(:meth:`~coopnav_mav.core.nav.hypotheses.Hypothesis.fuse`).  The filter never reads truth
(``Truth`` events are ignored) and holds no vehicle state of the UGV: the augmented PDOP
takes the anchor's position from the caller (``snapshot(anchor_pos_ecef_m)``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.nav.differential import DifferentialStatus
from coopnav_mav.core.nav.hypotheses import Hypothesis, HypothesisBank, Report
from coopnav_mav.core.nav.snapshot import NavSnapshot, empty_snapshot, health_of, snapshot_of
from coopnav_mav.core.nav.startup import StartUp, fix_solution
from coopnav_mav.core.nav.state import FilterState
from coopnav_mav.core.process import POS
from coopnav_mav.core.types import (
    AttitudeReport,
    GnssEpoch,
    ImuSample,
    StandaloneFix,
    UwbRange,
    VehicleState,
)

_OWN_COUNTERS = ("imu", "imu_stale", "gnss_epochs", "uwb", "inits")

__all__ = ["NavConfig", "NavSnapshot", "Navigator"]


class Navigator:
    """The UAV's filter.  Feed it events (``on_event`` or the ``on_*`` methods) in time
    order; read :meth:`snapshot`, :meth:`geometry_enu` and :meth:`pos_enu`."""

    def __init__(self, config: NavConfig | None = None) -> None:
        self.cfg = config or NavConfig()
        self._own = dict.fromkeys(_OWN_COUNTERS, 0)  # the rest live with each hypothesis
        self._bank = HypothesisBank()
        self._start = StartUp(self.cfg)
        # the reported solution, computed once per change of the filter (_reported)
        self._version = 0
        self._rep_version = -1
        self._rep: Report | None = None

    # ----------------------------------------------------------------------------- events
    def on_event(self, ev) -> None:
        """Dispatch one event (ImuSample first: it is 100 of every 106).  ``Truth`` is not
        the filter's: ignored; the UGV's ``VehicleState`` (its report) is the base of the
        double differences when no range carries it."""
        if isinstance(ev, ImuSample):
            self.on_imu(ev)
        elif isinstance(ev, GnssEpoch):
            self.on_gnss_epoch(ev)
        elif isinstance(ev, UwbRange):
            self.on_uwb_range(ev)
        elif isinstance(ev, StandaloneFix):
            self.on_fix(ev)
        elif isinstance(ev, AttitudeReport):
            self.on_attitude(ev)
        elif isinstance(ev, VehicleState) and ev.vehicle != self.cfg.vehicle:
            self._bank.on_ugv_state(ev)

    def on_epoch_end(self, t_gps_s: float) -> None:
        """Every event of the epoch at ``t_gps_s`` is in (a driver's end-of-epoch signal):
        a held start-up epoch starts now rather than at the next event."""
        if self._start.due(t_gps_s, before=False):
            self._start_held()
        if self._bank.end_instant(t_gps_s):
            self._version += 1

    def on_attitude(self, att: AttitudeReport) -> None:
        """The autopilot's attitude (MAVLink ATTITUDE): the start-up attitude when present."""
        if att.vehicle == self.cfg.vehicle and not self.initialised:
            self._version += 1
            self._start.att_report = att

    def on_fix(self, fix: StandaloneFix) -> None:
        """The UAV's own fix (a start-up prior; without a GNSS receiver, the start) or the
        UGV's (its anchor error model)."""
        self._version += 1
        if fix.vehicle != self.cfg.vehicle:
            self._bank.on_ugv_fix(fix)
        elif self._start.on_fix(fix) and not self.initialised:
            self._begin(fix.t_gps_s, [fix_solution(fix)], [])

    def on_imu(self, s: ImuSample) -> None:
        """Mechanise one sample (before start-up: accumulate it for levelling)."""
        self._start_held_before(s.t_gps_s)
        self._version += 1
        self._own["imu"] += 1
        if not self.initialised:
            self._start.on_imu(s)
        elif not self._bank.imu(s):
            self._own["imu_stale"] += 1

    def on_gnss_epoch(self, e: GnssEpoch) -> None:
        """The UAV's epoch: fused (before start-up: held for it; without a GNSS receiver:
        not the filter's); the UGV's: its anchor error model's."""
        self._start_held_before(e.t_gps_s)
        self._version += 1
        if e.vehicle != self.cfg.vehicle:
            self._bank.on_ugv_epoch(e)
            return
        self._own["gnss_epochs"] += 1
        if not self.cfg.use_gnss:
            return
        if self.initialised:
            self._bank.fuse(e)
        else:
            self._start.hold(e)

    def on_uwb_range(self, u: UwbRange) -> None:
        """One range: fused (before start-up: held with its epoch for it)."""
        self._start_held_before(u.t_gps_s)
        self._version += 1
        self._own["uwb"] += 1
        if not self.cfg.use_uwb:
            return
        if self.initialised:
            self._bank.fuse(u)
        else:
            self._start.on_range(u)

    # ------------------------------------------------------------------------ start-up
    def _start_held_before(self, t_gps_s: float) -> None:
        """An event of a later instant: the held epoch has all its events; start from it."""
        if self._start.due(t_gps_s):
            self._start_held()
        if self._bank.end_instant(t_gps_s, before=True):  # the differential fusion's
            self._version += 1

    def _start_held(self) -> None:
        self._version += 1
        self._begin(*self._start.take())

    def _begin(self, t_gps_s: float, roots: list, events: list) -> None:
        """Start the bank at the start-up's roots (:meth:`HypothesisBank.start`), or give up
        on them."""
        att = self._bank.start(self.cfg, t_gps_s, roots, events, self._start.attitude_at)
        if att is not None:
            self._start.attitude = att
            self._own["inits"] += 1

    # ------------------------------------------------------------------------- state
    @property
    def initialised(self) -> bool:
        return bool(self._bank.hyps)

    def range_fused_t(self, anchor_id: int) -> float | None:
        """When the running filter last fused a range of ``anchor_id`` (None: never): at
        once on the single-receiver path, at the instant's end on the differential one."""
        run = self._bank.running
        return None if run is None else run.uwb.fused_t.get(anchor_id)

    @property
    def ambiguous(self) -> bool:
        """More than one start-up solution is still being followed."""
        return len(self._bank.hyps) > 1

    @property
    def hypotheses(self) -> tuple[Hypothesis, ...]:
        """The hypotheses followed, the running one first (for tests and diagnostics)."""
        return tuple(self._bank.hyps)

    @property
    def state(self) -> FilterState | None:
        """The running filter's state (None before start-up); for tests and diagnostics."""
        h = self._bank.running
        return h.fs if h is not None else None

    @property
    def counters(self) -> dict[str, int]:
        """Event counts and the running filter's fusion counts (a copy)."""
        return self._bank.counters_with(self._own)

    @property
    def init_source(self) -> str:
        """Where the start-up attitude came from (``attitude``, ``levelling``...)."""
        att = self._start.attitude
        return att.source if att is not None else ""

    def differential(self) -> DifferentialStatus:
        """The running filter's relative solution to the UGV at its last epoch
        (:mod:`coopnav_mav.core.nav.differential`; ``single`` when off or not started)."""
        return self._bank.differential()

    def hypothesis_weights(self) -> np.ndarray:
        """Posterior probabilities of the hypotheses, running filter first
        (:meth:`HypothesisBank.weights`)."""
        return self._bank.weights()

    # ------------------------------------------------------------------------- outputs
    def _reported(self) -> Report:
        """:meth:`HypothesisBank.report` (the sphere quadrature: about a millisecond),
        computed once per change of the filter: every event that may change it bumps
        ``_version``.  Shared: callers copy what they hand out."""
        if self._rep_version != self._version:
            self._rep = self._bank.report()
            self._rep_version = self._version
        return self._rep

    def position(self) -> np.ndarray:
        """The reported position (ECEF, m; :meth:`HypothesisBank.report`); NaN before
        start-up."""
        if not self.initialised:
            return np.full(3, np.nan)
        rep = self._reported()
        return self._bank.running.fs.motion.pos() + rep.dx[POS]

    def pos_cov_ecef(self) -> np.ndarray:
        """The reported position's covariance (ECEF, m^2) propagated to the last covariance
        sub-step."""
        if not self.initialised:
            return np.full((3, 3), np.nan)
        return self._reported().P[POS, POS].copy()

    def pos_enu(self, frame: LocalFrame) -> np.ndarray:
        """The reported position in ``frame``'s ENU (m); NaN before start-up."""
        if not self.initialised:
            return np.full(3, np.nan)
        return frame.ecef2enu(self.position())

    def geometry_enu(self) -> np.ndarray:
        """The satellites used at the last epoch, ENU at the current position
        (:meth:`~coopnav_mav.core.nav.gnss.GnssFusion.geometry_enu`)."""
        h = self._bank.running
        return np.zeros((0, 4)) if h is None else h.gnss.geometry_enu(h.fs.motion.pos())

    def snapshot(self, anchor_pos_ecef_m: np.ndarray | None = None) -> NavSnapshot:
        """A copy of the filter's state and diagnostics (covariance propagated to now; the
        position and its covariance are the hypotheses' mixture while the start-up is
        ambiguous).  ``anchor_pos_ecef_m``: where the caller has the UWB anchor (the UGV),
        for the augmented PDOP (without one it is the GNSS PDOP)."""
        h = self._bank.running
        if h is None:
            t = self._start.t_imu if self._start.t_imu is not None else math.nan
            return empty_snapshot(t, MappingProxyType(self.counters), self._health())
        G = self.geometry_enu()
        rep = self._reported()  # (first: the bank's per-hypothesis report is this one's)
        return snapshot_of(h, rep, self.ambiguous, G, anchor_pos_ecef_m,
                           MappingProxyType(self.counters), self._health(),
                           self._bank.reported)  # fmt: skip

    def _health(self) -> Mapping[str, bool]:
        att = self._start.attitude
        guessed = att is not None and att.heading_guessed
        return health_of(self._bank.running, guessed, self.ambiguous)
