"""The UAV's navigation filter: tightly coupled GNSS/INS with UWB ranges (paper sec. 3.1-3.2).

Error-state EKF with closed-loop feedback (every update corrects the nominal and the error
state returns to zero).  This module is the orchestrator: it dispatches events in time
order (:meth:`Navigator.on_event`), holds the first UAV epoch until the events of its
instant are in (its UWB range comes after it in every stream) and hands it to the start-up
-- three satellites and a range are enough -- and reports: :meth:`Navigator.snapshot`, a
copy of everything a planner, an app or a dashboard reads, and
:meth:`Navigator.geometry_enu`, the satellite geometry for the planner.  The reported
solution is computed once per change of the filter, however often it is read.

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

from coopnav_mav.core import dop
from coopnav_mav.core.frames import LocalFrame, R_enu2ecef, ecef2lla
from coopnav_mav.core.nav.config import (
    ANCHOR_MODES,
    MOTION_MODELS,
    MULTIPATH_MODES,
    ORBIT_MODES,
    PHASE_MULTIPATH_MODES,
    NavConfig,
)
from coopnav_mav.core.nav.differential import DifferentialStatus
from coopnav_mav.core.nav.hypotheses import Hypothesis, HypothesisBank, Report
from coopnav_mav.core.nav.snapshot import NavSnapshot, empty_snapshot, snapshot_of
from coopnav_mav.core.nav.state import COUNTERS, FilterState
from coopnav_mav.core.nav.uwb import UwbFusion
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
UWB_ACTIVE_S = 5.0
"""A range fused this recently makes the health flag ``uwb_active``."""

__all__ = [
    "ANCHOR_MODES",
    "MOTION_MODELS",
    "MULTIPATH_MODES",
    "ORBIT_MODES",
    "PHASE_MULTIPATH_MODES",
    "NavConfig",
    "NavSnapshot",
    "Navigator",
]


class Navigator:
    """The UAV's filter.  Feed it events (``on_event`` or the ``on_*`` methods) in time
    order; read :meth:`snapshot`, :meth:`geometry_enu` and :meth:`pos_enu`."""

    def __init__(self, config: NavConfig | None = None) -> None:
        self.cfg = config or NavConfig()
        self._own = dict.fromkeys(_OWN_COUNTERS, 0)  # the rest live with each hypothesis
        self._bank = HypothesisBank()
        # start-up inputs
        self._lvl_f = [0.0, 0.0, 0.0]
        self._lvl_n = 0
        self._t_imu: float | None = None
        self._last_fix: StandaloneFix | None = None
        self._att_report: AttitudeReport | None = None
        self._pending: GnssEpoch | None = None
        self._pending_ranges: list[UwbRange] = []
        self._heading_guess = False
        self._init_source = ""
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
        if self._pending is not None and t_gps_s >= self._pending.t_gps_s - 1e-9:
            self._try_start()
        if self._bank.end_instant(t_gps_s):
            self._version += 1

    def on_attitude(self, att: AttitudeReport) -> None:
        """The autopilot's attitude (MAVLink ATTITUDE): the start-up attitude when present."""
        if att.vehicle == self.cfg.vehicle and not self.initialised:
            self._version += 1
            self._att_report = att

    def on_fix(self, fix: StandaloneFix) -> None:
        """The UAV's own fix (a start-up prior) or the UGV's (its anchor error model)."""
        self._version += 1
        if fix.vehicle == self.cfg.vehicle:
            if fix.fix_type >= 3:
                self._last_fix = fix
            return
        self._bank.on_ugv_fix(fix)

    def on_imu(self, s: ImuSample) -> None:
        """Mechanise one sample (before start-up: accumulate it for levelling)."""
        self._start_pending_before(s.t_gps_s)
        self._version += 1
        self._own["imu"] += 1
        if not self.initialised:
            self._lvl_f = [a + b for a, b in zip(self._lvl_f, s.f_b_mps2.tolist(), strict=True)]
            self._lvl_n += 1
            self._t_imu = s.t_gps_s
        elif not self._bank.imu(s):
            self._own["imu_stale"] += 1

    def on_gnss_epoch(self, e: GnssEpoch) -> None:
        """The UAV's epoch: fused (before start-up: held for it); the UGV's: its anchor
        error model's."""
        self._start_pending_before(e.t_gps_s)
        self._version += 1
        if e.vehicle != self.cfg.vehicle:
            self._bank.on_ugv_epoch(e)
            return
        self._own["gnss_epochs"] += 1
        if self.initialised:
            self._bank.fuse(e)
        else:
            self._pending, self._pending_ranges = e, []

    def on_uwb_range(self, u: UwbRange) -> None:
        """One range: fused (before start-up: held with its epoch for it)."""
        self._start_pending_before(u.t_gps_s)
        self._version += 1
        self._own["uwb"] += 1
        if not self.cfg.use_uwb:
            return
        if self.initialised:
            self._bank.fuse(u)
        elif self._pending is not None and abs(u.t_gps_s - self._pending.t_gps_s) < 0.5:
            self._pending_ranges.append(u)

    # ------------------------------------------------------------------------ start-up
    def _start_pending_before(self, t_gps_s: float) -> None:
        """An event of a later instant: the held epoch has all its events; start from it."""
        if self._pending is not None and t_gps_s > self._pending.t_gps_s + 1e-9:
            self._try_start()
        if self._bank.end_instant(t_gps_s, before=True):  # the differential fusion's
            self._version += 1

    def _try_start(self) -> None:
        """Hand the held epoch and its ranges to the start-up (:meth:`HypothesisBank.start`),
        or give up on it."""
        e, ranges = self._pending, self._pending_ranges
        self._pending, self._pending_ranges = None, []
        self._version += 1
        mean_f = np.array(self._lvl_f) / self._lvl_n if self._lvl_n else None
        att = self._bank.start(self.cfg, e, ranges, self._last_fix, mean_f, self._att_report)
        if att is not None:
            self._heading_guess = att.heading_guessed
            self._init_source = att.source
            self._own["inits"] += 1

    # ------------------------------------------------------------------------- state
    @property
    def initialised(self) -> bool:
        return bool(self._bank.hyps)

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
    def uwb(self) -> UwbFusion | None:
        h = self._bank.running
        return h.uwb if h is not None else None

    @property
    def counters(self) -> dict[str, int]:
        """Event counts and the running filter's fusion counts (a copy)."""
        out = dict.fromkeys(COUNTERS, 0)
        if self._bank.hyps:
            out.update(self._bank.hyps[0].fs.counters)
        out.update(self._own)
        out.update(self._bank.counters)
        out["hypotheses"] = len(self._bank.hyps)
        return out

    @property
    def init_source(self) -> str:
        """Where the start-up attitude came from (``attitude``, ``levelling``...)."""
        return self._init_source

    def differential(self) -> DifferentialStatus:
        """The running filter's relative solution to the UGV at its last epoch
        (:mod:`coopnav_mav.core.nav.differential`; ``single`` when off or not started)."""
        h = self._bank.running
        if h is None or h.diff is None:
            t = h.fs.motion.t if h is not None else math.nan
            return DifferentialStatus.single(t)
        return h.diff.status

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
        """``G`` (N, 4) of the satellites used at the last epoch, ENU at the current
        position (:func:`coopnav_mav.core.dop.geometry_matrix`, one clock column)."""
        h = self._bank.running
        if h is None or h.gnss.used_pos_rot.shape[0] == 0:
            return np.zeros((0, 4))
        r = h.fs.motion.pos()
        lat, lon, _ = ecef2lla(r)
        d = h.gnss.used_pos_rot - r
        u = d / np.linalg.norm(d, axis=1)[:, None]
        return dop.geometry_matrix(u @ R_enu2ecef(float(lat), float(lon)))

    def snapshot(self, anchor_pos_ecef_m: np.ndarray | None = None) -> NavSnapshot:
        """A copy of the filter's state and diagnostics (covariance propagated to now; the
        position and its covariance are the hypotheses' mixture while the start-up is
        ambiguous).  ``anchor_pos_ecef_m``: where the caller has the UWB anchor (the UGV),
        for the augmented PDOP (without one it is the GNSS PDOP)."""
        h = self._bank.running
        if h is None:
            t = self._t_imu if self._t_imu is not None else math.nan
            return empty_snapshot(t, MappingProxyType(self.counters), self._health())
        G = self.geometry_enu()
        return snapshot_of(h, self._reported(), self.ambiguous, G, anchor_pos_ecef_m,
                           MappingProxyType(self.counters), self._health())  # fmt: skip

    def _health(self) -> Mapping[str, bool]:
        h = self._bank.running
        return MappingProxyType(
            {
                "initialised": h is not None,
                "predict_only": h is None or h.gnss.predict_only,
                "few_sats": h is not None and h.gnss.few_sats,
                "heading_guessed": self._heading_guess,
                "uwb_active": h is not None and h.fs.motion.t - h.uwb.t_used < UWB_ACTIVE_S,
                "ambiguous": self.ambiguous,
            }
        )
