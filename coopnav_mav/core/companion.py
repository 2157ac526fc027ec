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
state: each driver decides when an epoch is complete -- lockstep from the simulator's
handshake, realtime from the app's epoch assembler (``coopnav_mav.app.epochs``: every
source of the instant in, or a deadline), replay the same, the experiment runner after the
world's step.

Keep-out, an invariant (:mod:`coopnav_mav.core.planner.safety`): the paper's 70 m circle
is centred on the UAV's *estimate* and takes the UAV as still.  Here the radius in force is
the configured one plus :meth:`Companion.keepout_inflation_m` -- ``keepout_sigma_k`` times
the horizontal sigma of the UAV's estimate and the UGV's report together, and a margin --
swept over the UAV's predicted track (:mod:`coopnav_mav.core.planner.track`: its published
mission when it has one, else its velocity): over the UGV's reaction time with the track's
spread for a UAV that turns or brakes hard (``reaction_s``, ``uav_accel_mps2``), and over the
plan's horizon.  Every strategy's step passes the safety rule: a step into the reaction
zone, or deeper into the swept one, is never sent; the UGV holds, or backs away when it
is inside (``rejected["unsafe_plan"]`` counts the steps replaced).  ``feasible`` plans
outside the swept zone to begin with.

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
from coopnav_mav.core.enums import NO_STRATEGY, UGV_ROLES, NavHealth
from coopnav_mav.core.frames import LocalFrame, ecef2lla
from coopnav_mav.core.models import uwb_range
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.navigator import Navigator, NavSnapshot
from coopnav_mav.core.planner import plan_step, safety, track
from coopnav_mav.core.planner.config import PlannerConfig
from coopnav_mav.core.planner.keepout import Zone, range_bound
from coopnav_mav.core.process import VEL
from coopnav_mav.core.types import (
    GnssEpoch,
    Mission,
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
UGV_SIGMA_UNKNOWN_M = 5.0
"""The UGV's horizontal sigma assumed for the keep-out when no range has said it lately."""
HYPOTHESIS_MIN_WEIGHT = 1e-3
"""The keep-out holds for every live hypothesis at least this probable."""
HEADING_MIN_SPEED_MPS = 0.2
"""The UGV's heading is its velocity's above this speed (else the last one known)."""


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
    listen to its link, no range is fused).  Keep-out (module docstring):
    ``keepout_sigma_k`` sigmas of inflation plus ``keepout_margin_m``; ``reaction_s`` the
    UGV's reaction time; ``uav_accel_mps2`` the hardest turn or stop assumed of the UAV;
    ``mission_cross_track_m`` how far it strays from its mission's line.
    ``origin_lla``: (lat_deg, lon_deg, h_m) of the local frame, or None."""

    nav: NavConfig = field(default_factory=NavConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    ugv_role: str = "planned"
    keepout_sigma_k: float = 3.0
    keepout_margin_m: float = 1.0
    reaction_s: float = 3.0
    uav_accel_mps2: float = 4.0
    mission_cross_track_m: float = 5.0
    origin_lla: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.ugv_role not in UGV_ROLES:
            raise ValueError(
                f"companion: unknown ugv_role {self.ugv_role!r} (choose from {', '.join(UGV_ROLES)})"
            )
        for name in ("keepout_sigma_k", "keepout_margin_m", "reaction_s", "uav_accel_mps2",
                     "mission_cross_track_m"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"companion: {name} must be a finite number >= 0, got {v!r}")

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
        self._heading: float | None = None  # the UGV's last known heading (ENU, from east)
        self.mission: Mission | None = None  # the UAV's, when it published one
        self._mission_enu: tuple | None = None  # (mission, frame, waypoints ENU)
        self.last_plan: tuple | None = None  # (zones, the plan's waypoints ENU) for views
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
        if tp is Mission:
            if event.vehicle == self.cfg.nav.vehicle and len(event.waypoints_ecef_m):
                self.mission = event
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
        )
        self.last_solution = sol
        out: list[Output] = [sol]
        # the planner plans for the most probable hypothesis: its objectives and its
        # keep-out take one Gaussian, and a two-root mixture's spread (about 100 m in the
        # building's three-satellite start) would push the UGV out of range of the UAV
        out.extend(self._plan(end, s, d.get("uwb_used", 0) > 0))
        return out

    def _ensure_frame(self, pos_uav_ecef_m: np.ndarray) -> LocalFrame:
        if self.frame is None:
            lat, lon, h = (float(v) for v in ecef2lla(pos_uav_ecef_m))
            if self.ugv is not None and np.all(np.isfinite(self.ugv.pos_ecef_m)):
                h = float(ecef2lla(self.ugv.pos_ecef_m)[2])
            self.frame = LocalFrame(lat, lon, h)
        return self.frame

    def keepout_inflation_m(self, pos_cov_enu_m2: np.ndarray, ugv_sigma_h_m: float) -> float:
        """What the keep-out radius grows by for an estimate of covariance
        ``pos_cov_enu_m2`` (the UAV's, ENU) and a UGV report of horizontal sigma
        ``ugv_sigma_h_m``: ``keepout_sigma_k`` sigmas of their horizontal distance (the larger
        horizontal axis of the UAV's ellipse and the UGV's sigma in quadrature) and the
        margin; 0 when the keep-out is off."""
        if self.cfg.planner.keepout_radius_m <= 0.0:
            return 0.0
        C = np.asarray(pos_cov_enu_m2, dtype=float)[:2, :2]
        lam = (
            float(np.max(np.linalg.eigvalsh(0.5 * (C + C.T))))
            if np.all(np.isfinite(C))
            else math.inf
        )
        sig = math.sqrt(max(lam, 0.0) + ugv_sigma_h_m**2)
        return self.cfg.keepout_sigma_k * sig + self.cfg.keepout_margin_m

    def keepout_radius_m(self, pos_cov_enu_m2: np.ndarray, ugv_sigma_h_m: float) -> float:
        """The keep-out radius in force (the configured one plus the inflation)."""
        base = self.cfg.planner.keepout_radius_m
        return base + self.keepout_inflation_m(pos_cov_enu_m2, ugv_sigma_h_m) if base > 0 else 0.0

    def _ugv_sigma_v(self, t: float) -> float:
        """The UGV's vertical sigma from the last range's vacc, or :data:`UGV_SIGMA_UNKNOWN_M`."""
        u = self._range
        if u is None or abs(u.t_gps_s - t) > STALE_RANGE_S or not math.isfinite(u.anchor_vacc_m):
            return UGV_SIGMA_UNKNOWN_M
        return float(u.anchor_vacc_m)

    def _ugv_sigma_h(self, t: float) -> float:
        """The UGV's horizontal sigma per axis from the last range's hacc (the horizontal
        radial accuracy: hacc / sqrt(2) an axis), or :data:`UGV_SIGMA_UNKNOWN_M`."""
        u = self._range
        if u is None or abs(u.t_gps_s - t) > STALE_RANGE_S or not math.isfinite(u.anchor_hacc_m):
            return UGV_SIGMA_UNKNOWN_M
        return float(u.anchor_hacc_m) / math.sqrt(2.0)

    def tracks(self, frame: LocalFrame, s: NavSnapshot, pos_enu_m: np.ndarray,
               horizon_s: float, step_s: float) -> track.Track:  # fmt: skip
        """The UAV's predicted track from ``pos_enu_m`` over ``horizon_s``
        (:mod:`~coopnav_mav.core.planner.track`): along its mission when it published one,
        else from its velocity.  A velocity track's spread is what the velocity's sigma and a
        turn or stop of ``uav_accel_mps2`` make of the reaction time, and no more beyond it:
        the sweep is where the UAV is expected to be, made again every epoch."""
        vel = frame.vec_ecef2enu(s.vel_ecef_mps)
        times = track.sample_times(horizon_s, step_s)
        m = self.mission
        if m is not None:
            if self._mission_enu is None or self._mission_enu[:2] != (m, frame):
                self._mission_enu = (m, frame, frame.ecef2enu(m.waypoints_ecef_m))
            wps = self._mission_enu[2]
            return track.from_mission(wps, m.cyclic, pos_enu_m, vel, times, m.speed_mps,
                                      self.cfg.mission_cross_track_m)  # fmt: skip
        sig_v = 0.0
        if s.P.shape[0] >= VEL.stop and np.all(np.isfinite(s.P[VEL, VEL])):
            R = frame.R_enu2ecef
            Pv = R.T @ s.P[VEL, VEL] @ R
            sig_v = math.sqrt(max(float(np.max(np.linalg.eigvalsh(Pv[:2, :2]))), 0.0))
        t_r = np.minimum(times, self.cfg.reaction_s)
        tr = track.from_velocity(pos_enu_m, vel, times, 0.0, 0.0)
        spread = self.cfg.keepout_sigma_k * sig_v * t_r + 0.5 * self.cfg.uav_accel_mps2 * t_r**2
        return replace(tr, spread_m=spread, sweep_spread_m=spread.copy())

    def zones(self, frame: LocalFrame, s: NavSnapshot, ugv_enu_m: np.ndarray, t: float,
              fused_range: bool) -> tuple[Zone, Zone, track.Track, float]:  # fmt: skip
        """``(reaction, sweep, the mode's sweep track, the radius in force)``: the keep-out
        swept over each live hypothesis' predicted track (weight at least
        :data:`HYPOTHESIS_MIN_WEIGHT`), each inflated by its own uncertainty, with the
        epoch's fused range as a second proof (:func:`~coopnav_mav.core.planner.keepout.
        range_bound`)."""
        pc = self.cfg.planner
        base = pc.keepout_radius_m
        mode = frame.ecef2enu(s.pos_mode[0])
        sweep_tr = self.tracks(frame, s, mode, pc.horizon_s, pc.horizon_step_s)
        if base <= 0:
            empty = Zone.swept([], 0.0)
            return empty, empty, sweep_tr, 0.0
        react_tr = self.tracks(frame, s, mode, self.cfg.reaction_s, 1.0)
        sig_g = self._ugv_sigma_h(t)
        hyps = [(frame.ecef2enu(p), C) for p, C, w in s.hypotheses if w >= HYPOTHESIS_MIN_WEIGHT]
        if not hyps:
            hyps = [(mode, s.pos_mode[1])]
        infl = [self.keepout_inflation_m(C, sig_g) for _, C in hyps]
        k = self.cfg.keepout_sigma_k
        u = self._range
        dz = None
        if fused_range and u is not None and abs(u.t_gps_s - t) < 0.5:
            vz = self._ugv_sigma_v(t)
            dz = max(h[2] - ugv_enu_m[2] + k * math.sqrt(max(C[2, 2], 0.0) + vz**2)
                     for h, C in hyps)  # fmt: skip
            if self._mission_enu is not None and self._mission_enu[1] is frame:
                # the autopilot holds its mission's height on its barometer, not on GNSS
                top = float(np.max(self._mission_enu[2][:, 2])) + self.cfg.mission_cross_track_m
                dz = min(dz, top + k * vz - ugv_enu_m[2])
        out = []
        for tr in (react_tr, sweep_tr):
            shifted = [_shifted(tr, h - mode) for h, _ in hyps]
            bound = None
            if dz is not None:
                P = tr.sweep_enu_m[:, :2]
                reach = float(np.max(np.hypot(*(P - P[0]).T) + tr.sweep_spread_m))
                b = range_bound(u.range_m, u.range_sigma_m, dz, reach,
                                base + self.cfg.keepout_margin_m, k)  # fmt: skip
                bound = None if b is None else (ugv_enu_m[:2].copy(), b)
            out.append(Zone.swept(shifted, base, infl, bound))
        return out[0], out[1], sweep_tr, base + max(infl)

    def _plan(self, end: EpochEnd, s: NavSnapshot, fused_range: bool = False) -> list[Output]:
        pc = self.cfg.planner
        t, seq = end.t_gps_s, end.epoch_seq
        ugv = self.ugv
        sig_g = self._ugv_sigma_h(t)
        fresh = ugv is not None and self._ugv_t is not None and abs(self._ugv_t - t) < 1.5
        planning = self.cfg.ugv_role == "planned"
        if not planning or not fresh:
            radius = self.keepout_radius_m(s.pos_cov_enu_m2, sig_g)
            return self._held(end, radius, "no_ugv_state" if planning else None)
        if not np.all(np.isfinite(ugv.pos_ecef_m)):
            radius = self.keepout_radius_m(s.pos_cov_enu_m2, sig_g)
            return self._held(end, radius, "ugv_position_unknown")
        # the planner plans for the most probable hypothesis: its objectives take one
        # Gaussian, and a two-root mixture's spread (about 100 m in the building's
        # three-satellite start) would push the UGV out of range of the UAV; the keep-out
        # holds for every live hypothesis
        pos_mode, cov_mode = s.pos_mode
        frame = self._ensure_frame(pos_mode)
        uav = frame.ecef2enu(pos_mode)
        ugv_enu = frame.ecef2enu(ugv.pos_ecef_m)
        self._update_heading(frame, ugv)
        G = self.nav.geometry_enu()
        react, sweep, sweep_tr, radius = self.zones(frame, s, ugv_enu, t, fused_range)
        cfg = replace(pc, keepout_radius_m=radius) if radius != pc.keepout_radius_m else pc
        anchor_cov, prev_anchor = self._anchor_terms(frame, t)
        try:
            res = plan_step(cfg, G, uav, ugv_enu, P_pos_enu_m2=cov_mode,
                            sigma_uwb_m=self.cfg.nav.uwb.filter_sigma_m,
                            anchor_cov_enu_m2=anchor_cov, prev_anchor_enu_m=prev_anchor,
                            prev_target_enu_m=self._target, uav_track=sweep_tr,
                            zone=sweep if pc.keepout_radius_m > 0 else None,
                            heading_rad=self._heading)  # fmt: skip
        except ValueError:
            return self._held(end, radius, "planner_input")
        self._target = res.target_enu_m if np.all(np.isfinite(res.target_enu_m)) else None
        nxt_en, why = safety.safe_step(pc, ugv_enu[:2], res.next_pos_ugv_enu_m[:2], react, sweep)
        nxt = np.array([nxt_en[0], nxt_en[1], ugv_enu[2]])
        self.last_plan = (react, sweep, res.plan_enu_m, frame)
        status = PlannerStatus(
            t, seq, pc.strategy, frame.enu2ecef(res.target_enu_m), radius,
            predicted_pdop=res.objective_next if res.objective == "pdop" else _pdop(G, uav, nxt),
            keepout_active=bool(why) or "keep-out" in res.reason,
        )  # fmt: skip
        self.last_status = status
        if why:
            self.rejected["unsafe_plan"] += 1
        if why == "keep-out: holding" or np.allclose(nxt[:2], ugv_enu[:2], atol=1e-9):
            return [status, UgvHold(t, seq)]
        return [status, UgvGoto(t, frame.enu2ecef(nxt), seq)]

    def _update_heading(self, frame: LocalFrame, ugv: VehicleState) -> None:
        v = frame.vec_ecef2enu(ugv.vel_ecef_mps) if np.all(np.isfinite(ugv.vel_ecef_mps)) else None
        if v is not None and math.hypot(v[0], v[1]) > HEADING_MIN_SPEED_MPS:
            self._heading = math.atan2(v[1], v[0])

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


def _shifted(tr: track.Track, d_enu_m: np.ndarray) -> track.Track:
    """The same track moved by ``d_enu_m`` (another hypothesis' place)."""
    if not np.any(d_enu_m):
        return tr
    return replace(tr, pos_enu_m=tr.pos_enu_m + d_enu_m, sweep_enu_m=tr.sweep_enu_m + d_enu_m[:2])
