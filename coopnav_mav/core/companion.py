"""The companion's core: ``Companion(config).step(event) -> [output]``, fed by the one feed
(:mod:`coopnav_mav.core.feed`) that every driver -- the live app, the log replay, the
experiments -- pushes its events into.

Inputs are the core's events (:mod:`coopnav_mav.core.types`: IMU samples, GNSS epochs,
standalone fixes, UWB ranges, the UGV's state, the autopilot's attitude) and
:class:`EpochEnd`, the feed's word that an epoch is complete; the simulator's truth is
dropped (the feed keeps it for scoring).  The companion is the one owner of the UGV's
reported state (:attr:`Companion.ugv`, :attr:`Companion.ugv_pos_ecef_m`: the planner, the
augmented PDOP and the view read it).  On ``EpochEnd`` it reports the epoch's solution,
plans the UGV's next position (with the UGV's role ``planned``) and maps the plan to a
command:

* ``NavSolution`` -- the navigator's snapshot at the end of the epoch;
* ``PlannerStatus`` -- the strategy, its target, the keep-out radius in force;
* ``UgvGoto`` (the next step of the plan, at most ``d_m`` from where the UGV reports it is,
  in the UGV's own navigation frame -- the frame it steers in) or ``UgvHold``.

Planning happens only on ``EpochEnd``, so the planner never uses the previous epoch's UGV
state; the feed's epoch assembler (:mod:`coopnav_mav.core.epochs`) alone decides when an
epoch is complete, for every driver: lockstep from the simulator's handshake (or its word
given in-process by :func:`coopnav_mav.core.feed.drive`), realtime when every source of the
instant is in or a deadline passed, a replay by the same rules on the log's data.

Keep-out: the paper's 70 m circle is centred on the UAV's *estimate*; with tens of metres
of error the UGV could stand inside the real zone.  The radius in force is the configured
one plus ``keepout_sigma_k`` times the estimate's horizontal sigma (largest axis), so the
real UAV is outside it with that many sigmas.  A planned step outside the geofence, or
inside the radius in force and closer to the UAV than the UGV already is (a UGV the
widening radius caught inside may back out), is never sent: the UGV holds and
``rejected["unsafe_plan"]`` counts it.

What the planner is given besides the geometry: the filter's ENU position covariance, the
anchor's reported accuracy (the last range's hacc/vacc), where the UGV stood for the ranges
the filter fused over the last ``LOS_MEMORY_S`` (their lines of sight are in the filter
already) and its own previous target (``feasible``'s ``filter`` objective uses them all).

The local ENU frame (the planner's) is fixed at the first solution, on the ground below
the UAV (the UGV's height when known), or at ``CompanionConfig.origin_lla``.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field, replace

import numpy as np

from coopnav_mav.core import dop
from coopnav_mav.core.enums import FIX_STATES, NO_STRATEGY, UGV_ROLES, NavHealth
from coopnav_mav.core.frames import LocalFrame, R_enu2ecef, ecef2lla
from coopnav_mav.core.models import uwb_range
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.navigator import Navigator, NavSnapshot
from coopnav_mav.core.planner import geofence, plan_step
from coopnav_mav.core.planner.config import PlannerConfig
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

DEGRADED_SIGMA_M = 50.0
"""A solution whose horizontal sigma exceeds this is flagged DEGRADED."""
STALE_RANGE_S = 5.0
"""The last range's anchor accuracy describes the UGV for this long."""
LOS_MEMORY_S = 120.0
"""The planner counts the lines of sight of this long past as already in the filter: the
correlation time of the UGV's GNSS error (the paper's multipath tau)."""
LOS_SPACING_M = 2.0
"""...one per this much of the UGV's travel (a parked UGV: one)."""
STALE_FIX_S = 0.5
"""The relative solution describes the epoch ending when it is this recent."""


@dataclass(frozen=True, slots=True)
class EpochEnd:
    """The driver's word that every event of GNSS epoch ``epoch_seq`` (at ``t_gps_s``) is in
    (``reason``: ``complete``, ``deadline``, ``lockstep``, ``log``)."""

    t_gps_s: float
    epoch_seq: int
    reason: str = "complete"


@dataclass(frozen=True, slots=True)
class CompanionConfig:
    """The companion's settings: the filter's, the planner's and the mapping to commands.

    ``ugv_role`` (:data:`~coopnav_mav.core.enums.UGV_ROLES`): ``planned`` (the default:
    the planner steers the UGV with ``planner.strategy``), ``parked`` (a ranging anchor the
    companion never commands: a hold each epoch), ``absent`` (no UGV: the feed does not
    listen to its link, no range is fused).  ``keepout_sigma_k``: see the module docstring.
    ``origin_lla``: (lat_deg, lon_deg, h_m) of the local frame, or None."""

    nav: NavConfig = field(default_factory=NavConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    ugv_role: str = "planned"
    keepout_sigma_k: float = 3.0
    origin_lla: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.ugv_role not in UGV_ROLES:
            raise ValueError(
                f"companion: unknown ugv_role {self.ugv_role!r} (choose from {', '.join(UGV_ROLES)})"
            )
        if not (math.isfinite(self.keepout_sigma_k) and self.keepout_sigma_k >= 0):
            raise ValueError(f"companion: keepout_sigma_k must be >= 0, got {self.keepout_sigma_k}")

    @property
    def strategy(self) -> str:
        """What the companion reports as its strategy (COOPNAV_PLANNER_STRATEGY): the
        planner's when it plans, the wire's ``none`` otherwise."""
        return self.planner.strategy if self.ugv_role == "planned" else NO_STRATEGY


Output = NavSolution | PlannerStatus | UgvGoto | UgvHold


class Companion:
    """The companion's core (module docstring).  Not thread-safe: one driver feeds it."""

    def __init__(self, config: CompanionConfig | None = None) -> None:
        self.cfg = config or CompanionConfig()
        self.nav = Navigator(self.cfg.nav)
        self.frame: LocalFrame | None = None
        if self.cfg.origin_lla is not None:
            lat, lon, h = self.cfg.origin_lla
            self.frame = LocalFrame(math.radians(lat), math.radians(lon), h)
        self.ugv: VehicleState | None = None  # the one owner of the UGV's reported state
        self.ugv_pos_ecef_m: np.ndarray | None = None  # ...and of where it last said it was
        self._epoch: GnssEpoch | None = None
        self._range: UwbRange | None = None
        self._target: np.ndarray | None = None  # the planner's last target, local ENU
        self._los: deque[tuple[float, np.ndarray]] = deque()  # (t, anchor ENU) of fused ranges
        self._ugv_t: float | None = None
        self._last_counters = dict(self.nav.counters)
        self.rejected: Counter[str] = Counter()
        self.last_solution: NavSolution | None = None
        self.last_status: PlannerStatus | None = None
        self.last_snapshot: NavSnapshot | None = None  # the navigator's, at the last epoch end

    # ------------------------------------------------------------------------- input
    def step(self, event) -> list[Output]:
        """Take one event; the outputs it causes (only ``EpochEnd`` causes any)."""
        tp = type(event)
        if tp is EpochEnd:
            return self._end_epoch(event)
        if tp is Truth:  # the simulator's: never the companion's business
            return []
        if tp is VehicleState:
            if event.vehicle != self.cfg.nav.vehicle:
                self.ugv = event
                self._ugv_t = event.t_gps_s
                if np.all(np.isfinite(event.pos_ecef_m)):
                    self.ugv_pos_ecef_m = np.asarray(event.pos_ecef_m, dtype=float).copy()
        elif tp is GnssEpoch and event.vehicle == self.cfg.nav.vehicle:
            self._epoch = event
        elif tp is UwbRange:
            self._range = event
            if np.all(np.isfinite(event.anchor_pos_ecef_m)):
                self.ugv_pos_ecef_m = np.asarray(event.anchor_pos_ecef_m, dtype=float).copy()
        self.nav.on_event(event)
        return []

    @property
    def epoch(self) -> GnssEpoch | None:
        """The last UAV GNSS epoch taken."""
        return self._epoch

    # ------------------------------------------------------------------------ output
    def _end_epoch(self, end: EpochEnd) -> list[Output]:
        nav = self.nav
        nav.on_epoch_end(end.t_gps_s)
        if not nav.initialised:
            return []
        s = nav.snapshot(self.ugv_pos_ecef_m)
        self.last_snapshot = s
        cnt = dict(nav.counters)
        d = {k: cnt.get(k, 0) - self._last_counters.get(k, 0) for k in cnt}
        self._last_counters = cnt
        health = NavHealth.INITIALISED
        if d.get("code_used", 0) >= 4 or (d.get("code_used", 0) >= 3 and d.get("uwb_used", 0)):
            health |= NavHealth.GNSS_OK
        if d.get("uwb_used", 0):
            health |= NavHealth.UWB_USED
        if d.get("uwb_rejected", 0):
            health |= NavHealth.UWB_REJECTED
        sig_h = float(np.max(s.pos_sigma_enu_m[:2]))
        if s.health["predict_only"] or not sig_h < DEGRADED_SIGMA_M:
            health |= NavHealth.DEGRADED
        sol = NavSolution(
            t_gps_s=end.t_gps_s,
            epoch_seq=end.epoch_seq,
            pos_ecef_m=s.pos_ecef_m,
            vel_ecef_mps=s.vel_ecef_mps,
            pos_cov_enu_m2=s.pos_cov_enu_m2,
            clock_bias_m=s.clock_bias_m,
            pdop_gnss=s.pdop_gnss,
            pdop_aug=s.pdop_aug,
            num_sats_used=len(s.sats_used),
            num_sats_gated=len(s.sats_gated),
            uwb_residual_m=s.uwb_residual_m if d.get("uwb", 0) else math.nan,
            uwb_test_ratio=s.uwb_test_ratio if d.get("uwb", 0) else math.nan,
            health=health,
            **self._relative(s, end.t_gps_s),
        )
        self.last_solution = sol
        out: list[Output] = [sol]
        # the planner plans for the most probable hypothesis: its objectives and its
        # keep-out take one Gaussian, and a two-root mixture's spread (about 100 m in the
        # building's three-satellite start) would push the UGV out of range of the UAV
        pos_mode, cov_mode = s.pos_mode
        out.extend(self._plan(end, pos_mode, cov_mode))
        return out

    def _relative(self, s: NavSnapshot, t_gps_s: float) -> dict:
        """The epoch's relative solution to the UGV (:meth:`Navigator.differential`) as
        NavSolution's fields, the baseline in the ENU frame at the solution."""
        d = self.nav.differential()
        if d.fix_state == FIX_STATES[0] or not abs(d.t_gps_s - t_gps_s) < STALE_FIX_S:
            return {}
        R = R_enu2ecef(s.lat_rad, s.lon_rad)
        return {"fix_state": d.fix_state, "fix_ratio": float(d.ratio),
                "fixed_count": int(d.n_fixed), "baseline_enu_m": R.T @ d.baseline_ecef_m}  # fmt: skip

    def _ensure_frame(self, pos_uav_ecef_m: np.ndarray) -> LocalFrame:
        if self.frame is None:
            lat, lon, h = (float(v) for v in ecef2lla(pos_uav_ecef_m))
            if self.ugv is not None and np.all(np.isfinite(self.ugv.pos_ecef_m)):
                h = float(ecef2lla(self.ugv.pos_ecef_m)[2])
            self.frame = LocalFrame(lat, lon, h)
        return self.frame

    def keepout_radius_m(self, sigma_h_m: float) -> float:
        """The keep-out radius in force for a UAV estimate of horizontal sigma ``sigma_h_m``."""
        base = self.cfg.planner.keepout_radius_m
        if base <= 0.0:
            return 0.0
        return base + self.cfg.keepout_sigma_k * sigma_h_m

    def _plan(
        self, end: EpochEnd, pos_uav_ecef_m: np.ndarray, pos_cov_enu_m2: np.ndarray
    ) -> list[Output]:
        pc = self.cfg.planner
        sig_h = float(np.max(np.sqrt(np.maximum(np.diag(pos_cov_enu_m2)[:2], 0.0))))
        t, seq = end.t_gps_s, end.epoch_seq
        ugv = self.ugv
        fresh = ugv is not None and self._ugv_t is not None and abs(self._ugv_t - t) < 1.5
        planning = self.cfg.ugv_role == "planned"
        if not planning or not fresh:
            return self._held(
                end, self.keepout_radius_m(sig_h), "no_ugv_state" if planning else None
            )
        if not np.all(np.isfinite(ugv.pos_ecef_m)):
            return self._held(end, self.keepout_radius_m(sig_h), "ugv_position_unknown")
        frame = self._ensure_frame(pos_uav_ecef_m)
        uav = frame.ecef2enu(pos_uav_ecef_m)
        ugv_enu = frame.ecef2enu(ugv.pos_ecef_m)
        G = self.nav.geometry_enu()
        radius = self.keepout_radius_m(sig_h)
        cfg = replace(pc, keepout_radius_m=radius) if radius != pc.keepout_radius_m else pc
        anchor_cov, prev_anchor = self._anchor_terms(frame, t)
        try:
            res = plan_step(cfg, G, uav, ugv_enu, P_pos_enu_m2=pos_cov_enu_m2,
                            sigma_uwb_m=self.cfg.nav.uwb.filter_sigma_m,
                            anchor_cov_enu_m2=anchor_cov, prev_anchor_enu_m=prev_anchor,
                            prev_target_enu_m=self._target)  # fmt: skip
        except ValueError:
            return self._held(end, radius, "planner_input")
        nxt = res.next_pos_ugv_enu_m
        self._target = res.target_enu_m if np.all(np.isfinite(res.target_enu_m)) else None
        inside = radius > 0 and float(np.hypot(*(nxt[:2] - uav[:2]))) < radius - 1e-6
        # the step may start inside (a UGV backing out): refuse only a step that goes deeper
        deeper = inside and np.hypot(*(nxt[:2] - uav[:2])) < np.hypot(*(ugv_enu[:2] - uav[:2]))
        fenced = pc.geofence_enu_m is not None and not bool(
            geofence.inside_polygon(nxt[None, :2], pc.geofence_enu_m)[0]
        )
        status = PlannerStatus(
            t, seq, pc.strategy, frame.enu2ecef(res.target_enu_m), radius,
            predicted_pdop=res.objective_next if res.objective == "pdop" else _pdop(G, uav, nxt),
            keepout_active="keep-out" in res.reason,
        )  # fmt: skip
        self.last_status = status
        if deeper or fenced or not np.all(np.isfinite(nxt)):
            self.rejected["unsafe_plan"] += 1
            return [status, UgvHold(t, seq)]
        target = np.array([nxt[0], nxt[1], ugv_enu[2]])
        return [status, UgvGoto(t, frame.enu2ecef(target), seq)]

    def _held(self, end: EpochEnd, radius_m: float, reason: str | None) -> list[Output]:
        """No plan this epoch: a status without a target, which becomes ``last_status``
        (what the dashboard shows: never the target of an earlier epoch), and a hold;
        ``reason`` is counted in :attr:`rejected` when given."""
        if reason is not None:
            self.rejected[reason] += 1
        self.last_status = PlannerStatus(
            end.t_gps_s, end.epoch_seq, self.cfg.strategy, None, radius_m
        )
        return [self.last_status, UgvHold(end.t_gps_s, end.epoch_seq)]

    def _anchor_terms(self, frame: LocalFrame, t: float):
        """For the ``filter`` objective: the UGV's reported position covariance (ENU, from
        the last range's hacc/vacc) and where the UGV stood for the ranges the filter
        fused over the last ``LOS_MEMORY_S`` (their lines of sight are in the filter's P),
        one point per ``LOS_SPACING_M`` of the UGV's travel."""
        u = self._range
        if u is None or abs(u.t_gps_s - t) > STALE_RANGE_S:
            self._los.clear()
            return None, None
        h = u.anchor_hacc_m if math.isfinite(u.anchor_hacc_m) else math.nan
        v = u.anchor_vacc_m if math.isfinite(u.anchor_vacc_m) else h
        # hacc read as the navigator reads it: the horizontal radial sigma (hacc^2/2 an axis)
        ok = math.isfinite(h) and math.isfinite(v)
        cov = np.diag(uwb_range.anchor_var_enu(h, v)) if ok else None
        used = self.last_solution is not None and bool(
            self.last_solution.health & NavHealth.UWB_USED
        )
        if used and abs(u.t_gps_s - t) < 1e-3 and np.all(np.isfinite(u.anchor_pos_ecef_m)):
            a = frame.ecef2enu(u.anchor_pos_ecef_m)
            if not self._los or np.linalg.norm(a - self._los[-1][1]) >= LOS_SPACING_M:
                self._los.append((t, a))
        while self._los and t - self._los[0][0] > LOS_MEMORY_S:
            self._los.popleft()
        return cov, np.array([a for _, a in self._los]) if self._los else None


def _pdop(G: np.ndarray, uav_enu: np.ndarray, ugv_enu: np.ndarray) -> float:
    if G.shape[0] == 0:
        return math.inf
    u = dop.uwb_unit_vectors(uav_enu, ugv_enu[None, :])
    return float(dop.augmented_pdop_batch(G, u)[0])
