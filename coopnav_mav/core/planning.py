"""The companion's planning half: from the navigator's snapshot at an epoch's end to each
planned UGV's command, through the keep-out that holds whatever the strategy.

Per epoch (:meth:`Planning.plan`):

1. **The UAV's predicted track** (:meth:`Planning.track`, :mod:`.planner.track`): along its
   published mission when it has one, else from its velocity.
2. **The keep-out zones** of each UGV (:meth:`Planning.zones`): the configured radius plus
   :meth:`Planning.inflation_m` -- ``keepout_sigma_k`` sigmas of the UAV's horizontal
   estimate and the UGV's report together, and a margin --, for every live hypothesis of the
   navigator (its own place and ellipse), swept over the track for the UGV's reaction time
   (with a turn or stop of ``uav_accel_mps2`` meanwhile) and for the plan's horizon; the
   UGV's range of the epoch, when the filter fused it, is the second piece of evidence
   (:func:`.planner.keepout.range_floor_m`: a range says how far the UAV is whatever its
   estimate says, with the UAV's height bounded by its estimate or its mission's), joined
   to the first: the UAV is where the estimate's discs and the range both allow.
3. **The plan** (:func:`.planner.plan_steps`): the strategy's step for each UGV (two UGVs
   with ``feasible``: planned jointly); ``feasible`` plans outside the swept zone already,
   the paper's strategies know only the circle of the radius in force round the UAV.
4. **The safety rule** (:func:`.planner.safety.safe_step`), each UGV's last word: a step into
   its reaction zone, or deeper into its swept one, is never sent; it holds, or backs away
   when inside (:attr:`Planning.keepout` counts the steps replaced: ``holding``,
   ``backing away``; not rejections, the rule at work).

The plan is for the navigator's most probable hypothesis (the objectives take one Gaussian:
a two-root mixture's spread, about 100 m in the building's three-satellite start, would
push the UGV out of range of the UAV); the keep-out holds for every live one.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np

from coopnav_mav.core import dop
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.nav.snapshot import NavSnapshot
from coopnav_mav.core.planner import plan_steps, safety, track
from coopnav_mav.core.planner.keepout import Zone, range_floor_m
from coopnav_mav.core.process import VEL
from coopnav_mav.core.types import Mission, PlannerStatus, UgvGoto, UgvHold
from coopnav_mav.core.ugvstate import UgvBook

HYPOTHESIS_MIN_WEIGHT = 1e-3
"""The keep-out holds for every live hypothesis at least this probable."""


class Planning:
    """The planning half of :class:`~coopnav_mav.core.companion.Companion` (module
    docstring): its configuration, the UAV's mission, the zones and plans of the last epoch
    (:attr:`last`, for views: per UGV ``(reaction zone, swept zone, plan waypoints ENU)``)."""

    def __init__(self, cfg) -> None:
        self.cfg = cfg  # the CompanionConfig
        self.mission: Mission | None = None
        self._mission_enu: tuple | None = None  # (mission, frame, waypoints ENU)
        self.rejected: Counter[str] = Counter()  # epochs it could not plan, by reason
        self.keepout: Counter[str] = Counter()  # steps the safety rule replaced, by what
        self.last: dict[str, tuple] = {}

    def on_mission(self, m: Mission) -> None:
        if len(m.waypoints_ecef_m):
            self.mission = m

    # ------------------------------------------------------------------ the keep-out
    def inflation_m(self, pos_cov_enu_m2: np.ndarray, ugv_sigma_h_m: float) -> float:
        """What the keep-out radius grows by for a UAV estimate of covariance
        ``pos_cov_enu_m2`` (ENU) and a UGV report of horizontal sigma ``ugv_sigma_h_m``:
        ``keepout_sigma_k`` sigmas of their horizontal distance (the larger horizontal axis
        of the UAV's ellipse and the UGV's sigma in quadrature) and the margin; 0 when the
        keep-out is off."""
        if self.cfg.planner.keepout_radius_m <= 0.0:
            return 0.0
        C = np.asarray(pos_cov_enu_m2, dtype=float)[:2, :2]
        ok = np.all(np.isfinite(C))
        lam = float(np.max(np.linalg.eigvalsh(0.5 * (C + C.T)))) if ok else math.inf
        sig = math.sqrt(max(lam, 0.0) + ugv_sigma_h_m**2)
        return self.cfg.keepout_sigma_k * sig + self.cfg.keepout_margin_m

    def radius_m(self, pos_cov_enu_m2: np.ndarray, ugv_sigma_h_m: float) -> float:
        """The keep-out radius in force (the configured one plus the inflation)."""
        base = self.cfg.planner.keepout_radius_m
        return base + self.inflation_m(pos_cov_enu_m2, ugv_sigma_h_m) if base > 0 else 0.0

    def mission_enu(self, frame: LocalFrame) -> np.ndarray | None:
        m = self.mission
        if m is None:
            return None
        if self._mission_enu is None or self._mission_enu[:2] != (m, frame):
            self._mission_enu = (m, frame, frame.ecef2enu(np.atleast_2d(m.waypoints_ecef_m)))
        return self._mission_enu[2]

    def track(self, frame: LocalFrame, s: NavSnapshot, pos_enu_m: np.ndarray,
              horizon_s: float, step_s: float) -> track.Track:  # fmt: skip
        """The UAV's predicted track from ``pos_enu_m`` over ``horizon_s``: along its mission
        when it published one, else from its velocity.  A velocity track's spread is what
        the velocity's sigma and a turn or stop of ``uav_accel_mps2`` make of the reaction
        time, and no more beyond it: the sweep is where the UAV is expected to be, made
        again every epoch."""
        vel = frame.vec_ecef2enu(s.vel_ecef_mps)
        times = track.sample_times(horizon_s, step_s)
        wps = self.mission_enu(frame)
        if wps is not None:
            m = self.mission
            return track.from_mission(wps, m.cyclic, pos_enu_m, vel, times, m.speed_mps,
                                      self.cfg.mission_cross_track_m)  # fmt: skip
        sig_v = 0.0
        if s.P.shape[0] >= VEL.stop and np.all(np.isfinite(s.P[VEL, VEL])):
            R = frame.R_enu2ecef
            Pv = R.T @ s.P[VEL, VEL] @ R
            sig_v = math.sqrt(max(float(np.max(np.linalg.eigvalsh(Pv[:2, :2]))), 0.0))
        t_r = np.minimum(times, self.cfg.reaction_s)
        tr = track.from_velocity(pos_enu_m, vel, times)
        spread = self.cfg.keepout_sigma_k * sig_v * t_r + 0.5 * self.cfg.uav_accel_mps2 * t_r**2
        return replace(tr, spread_m=spread, sweep_spread_m=spread.copy())

    def zones(self, frame: LocalFrame, s: NavSnapshot, book: UgvBook, ugv_enu_m: np.ndarray,
              t: float, tracks) -> tuple[Zone, Zone, float]:  # fmt: skip
        """One UGV's ``(reaction zone, swept zone, radius in force)`` (module docstring, 2);
        ``tracks``: the mode's (reaction, sweep) tracks."""
        base = self.cfg.planner.keepout_radius_m
        if base <= 0:
            empty = Zone.swept([], 0.0)
            return empty, empty, 0.0
        mode = frame.ecef2enu(s.pos_mode[0])
        sig_g = book.sigma_h_m(t)
        hyps = [(frame.ecef2enu(p), C) for p, C, w in s.hypotheses if w >= HYPOTHESIS_MIN_WEIGHT]
        if not hyps:
            hyps = [(mode, s.pos_mode[1])]
        infl = [self.inflation_m(C, sig_g) for _, C in hyps]
        k = self.cfg.keepout_sigma_k
        u = book.fused_range(t)
        dz = None
        if u is not None:
            vz = book.sigma_v_m(t)
            dz = max(h[2] - ugv_enu_m[2] + k * math.sqrt(max(C[2, 2], 0.0) + vz**2)
                     for h, C in hyps)  # fmt: skip
            wps = self.mission_enu(frame)
            if wps is not None:  # the autopilot holds its mission's height on its barometer
                top = float(np.max(wps[:, 2])) + self.cfg.mission_cross_track_m
                dz = min(dz, top + k * vz - ugv_enu_m[2])
        out = []
        for tr in tracks:
            shifted = [_shifted(tr, h - mode) for h, _ in hyps]
            floor = None
            if dz is not None:
                P = tr.sweep_enu_m[:, :2]
                reach = float(np.max(np.hypot(*(P - P[0]).T) + tr.sweep_spread_m))
                rho = range_floor_m(u.range_m, u.range_sigma_m, dz, reach, k)
                floor = None if rho is None else (ugv_enu_m[:2].copy(), rho)
            out.append(Zone.swept(shifted, base, infl, floor, base + self.cfg.keepout_margin_m))
        # the radius in force: the reaction zone's widest (what the paper's strategies'
        # circle must keep to for their steps to pass the safety rule)
        return out[0], out[1], float(np.max(out[0].radius_m))

    # ------------------------------------------------------------------ the plan
    def plan(self, end, s: NavSnapshot, frame: LocalFrame, books: list[UgvBook], G: np.ndarray):
        """Every planned UGV's status and command for the epoch ``end`` (module docstring)."""
        pc = self.cfg.planner
        t, seq = end.t_gps_s, end.epoch_seq
        pos_mode, cov_mode = s.pos_mode
        uav = frame.ecef2enu(pos_mode)
        tracks = (self.track(frame, s, uav, self.cfg.reaction_s, 1.0),
                  self.track(frame, s, uav, pc.horizon_s, pc.horizon_step_s))  # fmt: skip
        enus, zs = [], []
        for b in books:
            b.update_heading(frame)
            e = frame.ecef2enu(b.state.pos_ecef_m)
            enus.append(e)
            zs.append(self.zones(frame, s, b, e, t, tracks))
        radius = max(z[2] for z in zs)
        cfg = replace(pc, keepout_radius_m=radius) if radius != pc.keepout_radius_m else pc
        terms = [b.anchor_terms(frame, t) for b in books]
        try:
            results = plan_steps(
                cfg, G, uav, enus, P_pos_enu_m2=cov_mode,
                sigma_uwb_m=self.cfg.nav.uwb.filter_sigma_m,
                anchor_covs=[a for a, _ in terms], prev_anchors=[p for _, p in terms],
                prev_targets=[b.target_enu_m for b in books], uav_track=tracks[1],
                zones=[z[1] if pc.keepout_radius_m > 0 else None for z in zs],
                headings=[b.heading_rad for b in books],
            )  # fmt: skip
        except ValueError:
            return [o for b in books for o in self.held(end, b, radius, "planner_input")]
        out = []
        for b, e, (react, sweep, _r), res in zip(books, enus, zs, results, strict=True):
            b.target_enu_m = res.target_enu_m if np.all(np.isfinite(res.target_enu_m)) else None
            nxt_en, why = safety.safe_step(pc, e[:2], res.next_pos_ugv_enu_m[:2], react, sweep)
            nxt = np.array([nxt_en[0], nxt_en[1], e[2]])
            self.last[b.vehicle] = (react, sweep, res.plan_enu_m)
            pdop = res.objective_next if res.objective == "pdop" else _pdop(G, uav, nxt)
            status = PlannerStatus(t, seq, pc.strategy, frame.enu2ecef(res.target_enu_m), radius,
                                   predicted_pdop=pdop,
                                   keepout_active=bool(why) or "keep-out" in res.reason,
                                   vehicle=b.vehicle)  # fmt: skip
            if why:
                self.keepout[why.removeprefix("keep-out: ")] += 1
            if why == "keep-out: holding" or np.allclose(nxt[:2], e[:2], atol=1e-9):
                out += [status, UgvHold(t, seq, b.vehicle)]
            else:
                out += [status, UgvGoto(t, frame.enu2ecef(nxt), seq, b.vehicle)]
        return out

    def held(self, end, book: UgvBook, radius_m: float, reason: str | None) -> list:
        """No plan for ``book``'s UGV this epoch: a status without a target (what the
        dashboard shows: never an earlier epoch's target) and a hold; ``reason`` is counted
        in :attr:`rejected` when given."""
        if reason is not None:
            self.rejected[reason] += 1
        self.last.pop(book.vehicle, None)
        st = PlannerStatus(end.t_gps_s, end.epoch_seq, self.cfg.strategy, None, radius_m,
                           vehicle=book.vehicle)  # fmt: skip
        return [st, UgvHold(end.t_gps_s, end.epoch_seq, book.vehicle)]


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
