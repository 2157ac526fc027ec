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
* ``PlannerStatus`` -- per UGV: the strategy, its target, the keep-out radius in force;
* ``UgvGoto`` (the next step of the plan, at most ``d_m`` from where the UGV reports it is,
  in the UGV's own navigation frame -- the frame it steers in) or ``UgvHold``, per UGV.

Planning happens only on ``EpochEnd``, so the planner never uses the previous epoch's UGV
state; the feed's epoch assembler (:mod:`coopnav_mav.core.epochs`) alone decides when an
epoch is complete, for every driver: lockstep from the simulator's handshake (or its word
given in-process by :func:`coopnav_mav.core.feed.drive`), realtime when every source of the
instant is in or a deadline passed, a replay by the same rules on the log's data.

The planning half (the keep-out that holds whatever the strategy, the predicted track,
the plans, one or two UGVs) is :mod:`coopnav_mav.core.planning`; what the companion knows
of each UGV is a :class:`~coopnav_mav.core.ugvstate.UgvBook` (:attr:`Companion.ugvs`).

The local ENU frame (the planner's) is fixed at the first solution, on the ground below
the UAV (the UGV's height when known), or at ``CompanionConfig.origin_lla``.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace

import numpy as np

from coopnav_mav.core.enums import FIX_STATES, NO_STRATEGY, UGV_ROLES, NavHealth
from coopnav_mav.core.frames import LocalFrame, R_enu2ecef, ecef2lla
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.navigator import Navigator, NavSnapshot
from coopnav_mav.core.planner.config import PlannerConfig
from coopnav_mav.core.planning import Planning
from coopnav_mav.core.sitemap import SiteMap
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
from coopnav_mav.core.ugvstate import UgvBook

DEGRADED_SIGMA_M = 50.0
"""A solution whose horizontal sigma exceeds this is flagged DEGRADED."""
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
    listen to its link, no range is fused).  ``ugvs``: the UGVs, by vehicle (link) name,
    and ``anchor_ids`` their radios' ids in the ranges (RANGING_BEACON's ``beacon_id``),
    one each; two are planned jointly.  ``site_map``: the buildings the UGVs cannot enter
    (the planner's obstacles, in whatever frame the companion fixes).  Keep-out
    (:mod:`coopnav_mav.core.planning`):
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
    ugvs: tuple[str, ...] = ("ugv",)
    anchor_ids: tuple[int, ...] = (2,)
    site_map: SiteMap | None = None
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
        if not (1 <= len(self.ugvs) <= 2) or len(set(self.ugvs)) != len(self.ugvs):
            raise ValueError(f"companion: ugvs must be one or two distinct names, got {self.ugvs}")
        if "uav" in self.ugvs or self.nav.vehicle in self.ugvs:
            raise ValueError("companion: a UGV cannot be named as the UAV")
        if len(self.anchor_ids) != len(self.ugvs) or len(set(self.anchor_ids)) != len(self.ugvs):
            raise ValueError("companion: anchor_ids must be one distinct id per UGV")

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
        # the one owner of the UGVs' reported states, by vehicle name
        self.ugvs: dict[str, UgvBook] = {
            v: UgvBook(v, a) for v, a in zip(self.cfg.ugvs, self.cfg.anchor_ids, strict=True)
        }
        self._by_anchor = {b.anchor_id: b for b in self.ugvs.values()}
        self.planning = Planning(self.cfg)
        self._obstacles: tuple | None = None  # (frame, the map's footprints in it)
        self._epoch: GnssEpoch | None = None
        self._last_counters = dict(self.nav.counters)
        self.last_solution: NavSolution | None = None
        self.last_statuses: dict[str, PlannerStatus] = {}
        self.last_snapshot: NavSnapshot | None = None  # the navigator's, at the last epoch end

    @property
    def ugv(self) -> VehicleState | None:
        """The first UGV's last reported state."""
        return next(iter(self.ugvs.values())).state

    @property
    def ugv_pos_ecef_m(self) -> np.ndarray | None:
        """Where the first UGV last said it was (its state or its range's anchor)."""
        return next(iter(self.ugvs.values())).pos_ecef_m

    @property
    def last_status(self) -> PlannerStatus | None:
        """The first UGV's planner status of the last epoch."""
        return self.last_statuses.get(self.cfg.ugvs[0])

    @property
    def rejected(self) -> Counter:
        """What the planning half refused or could not do, by reason."""
        return self.planning.rejected

    @property
    def mission(self) -> Mission | None:
        return self.planning.mission

    # ------------------------------------------------------------------------- input
    def step(self, event) -> list[Output]:
        """Take one event; the outputs it causes (only ``EpochEnd`` causes any)."""
        tp = type(event)
        if tp is EpochEnd:
            return self._end_epoch(event)
        if tp is Truth:  # the simulator's: never the companion's business
            return []
        if tp is Mission:
            if event.vehicle == self.cfg.nav.vehicle:
                self.planning.on_mission(event)
            return []
        if tp is VehicleState:
            b = self.ugvs.get(event.vehicle)
            if b is not None:
                b.on_state(event)
        elif tp is GnssEpoch and event.vehicle == self.cfg.nav.vehicle:
            self._epoch = event
        elif tp is UwbRange:
            b = self._by_anchor.get(event.anchor_id)
            if b is not None:
                b.on_range(event)
                self.nav.on_event(event)
                return []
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
        for b in self.ugvs.values():  # the ranges the filter took, now its instant is closed
            if b.range is not None and nav.range_fused_t(b.anchor_id) == b.range.t_gps_s:
                b.on_fused(b.range)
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
        out.extend(self._plan(end, s))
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

    def _plan(self, end: EpochEnd, s: NavSnapshot) -> list[Output]:
        """Each UGV's status and command (:mod:`coopnav_mav.core.planning`): a hold and a
        status without a target for every UGV that cannot be planned."""
        pl = self.planning
        t = end.t_gps_s
        planning = self.cfg.ugv_role == "planned"
        out: list[Output] = []
        ready = []
        for b in self.ugvs.values():
            radius = pl.radius_m(s.pos_cov_enu_m2, b.sigma_h_m(t))
            if not planning or not b.fresh(t):
                out += pl.held(end, b, radius, "no_ugv_state" if planning else None)
            elif not np.all(np.isfinite(b.state.pos_ecef_m)):
                out += pl.held(end, b, radius, "ugv_position_unknown")
            else:
                ready.append(b)
        if ready:
            frame = self._ensure_frame(s.pos_mode[0])
            self._set_obstacles(frame)
            out += pl.plan(end, s, frame, ready, self.nav.geometry_enu())
        self.last_statuses = {o.vehicle: o for o in out if type(o) is PlannerStatus}
        return out

    def _set_obstacles(self, frame: LocalFrame) -> None:
        """The map's footprints as the planner's obstacles, once the frame is fixed."""
        m = self.cfg.site_map
        if m is None or (self._obstacles is not None and self._obstacles[0] is frame):
            return
        polys = m.footprints_enu(frame)
        self._obstacles = (frame, polys)
        pc = self.planning.cfg.planner
        extra = tuple(pc.obstacles_enu_m or ())
        self.planning.cfg = replace(self.planning.cfg,
                                    planner=replace(pc, obstacles_enu_m=extra + polys))  # fmt: skip
