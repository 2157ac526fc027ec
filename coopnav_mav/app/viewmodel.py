"""The companion's state -> :class:`~coopnav_mav.ui.view.DashboardView` (plain values only).

Built once per epoch in the app's loop (and once a second while the UAV link is lost) and
handed to the dashboard's thread (:class:`~coopnav_mav.ui.live.LiveDashboard`), which draws
it when it gets to it.  Sources:

* the navigator's snapshot of the last epoch's end (``companion.last_snapshot``: the one
  the companion took for its solution, not computed again): satellites (az/el,
  used/gated, code test ratios), the UWB range, residual and ratio, counters and health;
* the UAV receiver's last :class:`~coopnav_mav.core.types.GnssEpoch`: C/N0 per satellite;
* the companion: its last solution, planner status (strategy, target, keep-out radius),
  the UGV's reported state (the companion owns it);
* the simulator's truth, when there is one (the error shown), from the feed;
* the app: link statistics, the UGV's mode as the supervisor knows it, a status line.

Everything is in the companion's local ENU frame (``companion.frame``, fixed at its first
plan), or, before it has one, a frame at the first solution.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from coopnav_mav.core.consistency import RATIO_RANGE
from coopnav_mav.core.frames import LocalFrame, ecef2lla
from coopnav_mav.core.runrecord import solution_error
from coopnav_mav.core.types import GnssEpoch, NavSolution, Truth
from coopnav_mav.ui.view import (
    HISTORY_LEN,
    PATH_POINTS_MAX,
    SAT_GATED,
    SAT_UNUSED,
    SAT_USED,
    DashboardView,
    DopView,
    HealthView,
    LinkView,
    RtkView,
    SatView,
    UavView,
    UgvView,
    UwbView,
    decimate_path,
)

TRUTH_MATCH_S = 0.05
CONSISTENCY_WINDOW = 60  # epochs: the dashboard's NEES figures are of the last minute
PATH_KEEP = 4 * PATH_POINTS_MAX  # raw points kept before decimation


def _vec(v) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))


class ViewBuilder:
    """Keeps the short histories (PDOP, the UGV's path) and builds views."""

    def __init__(self, strategy: str = ""):
        self.strategy = strategy
        self.frame: LocalFrame | None = None
        self.pdop_gnss: deque[float] = deque(maxlen=HISTORY_LEN)
        self.pdop_aug: deque[float] = deque(maxlen=HISTORY_LEN)
        self.path: deque[tuple[float, float, float]] = deque(maxlen=PATH_KEEP)
        self._last_ugv_t = -math.inf
        self.scored: deque[tuple[float, float, float]] = deque(maxlen=CONSISTENCY_WINDOW)
        self._last_scored_t = -math.inf
        self._t_first = math.nan  # the first solution's time: the flight's clock starts

    def _frame(self, companion, sol: NavSolution | None) -> LocalFrame | None:
        if companion.frame is not None:
            if self.frame is not companion.frame:
                self.frame = companion.frame
                self.path.clear()  # drawn in the companion's frame from now on
            return self.frame
        if self.frame is None and sol is not None and np.all(np.isfinite(sol.pos_ecef_m)):
            self.frame = LocalFrame.at_ecef(sol.pos_ecef_m)
        return self.frame

    def build(
        self,
        companion,
        *,
        epoch: GnssEpoch | None,
        links: tuple[LinkView, ...],
        ugv_mode: str,
        ugv_armed: bool | None,
        status: str,
        elapsed_s: float,
        stale: bool = False,
        solution: NavSolution | None = None,
        truth: Truth | None = None,
        site: str = "",
    ) -> DashboardView:
        """``truth``: the simulator's UAV truth (the error shown), when there is one;
        ``ugv_mode`` "" and ``ugv_armed`` None: not reported yet; ``site``: where the
        vehicles are, when the app knows."""
        sol = solution if solution is not None else companion.last_solution
        if sol is not None and math.isnan(self._t_first):
            self._t_first = float(sol.t_gps_s)
        frame = self._frame(companion, sol)
        snap = companion.last_snapshot
        if snap is None:  # no epoch has ended yet: the navigator's (empty) state
            snap = companion.nav.snapshot()
        ps = companion.last_status
        if sol is not None and not stale:
            self.pdop_gnss.append(float(sol.pdop_gnss))
            self.pdop_aug.append(float(sol.pdop_aug))
        uav = UavView()
        pos_uav = None
        if sol is not None and frame is not None:
            pos_uav = frame.ecef2enu(sol.pos_ecef_m)
            lat, lon, h = (float(v) for v in ecef2lla(np.asarray(sol.pos_ecef_m, float)))
            sig = np.sqrt(np.clip(np.diag(np.asarray(sol.pos_cov_enu_m2, float)), 0.0, None))
            err = None
            tr = truth
            if tr is not None and abs(tr.t_gps_s - sol.t_gps_s) <= TRUTH_MATCH_S:
                err = _vec(pos_uav - frame.ecef2enu(tr.pos_ecef_m))
                if not stale and sol.t_gps_s > self._last_scored_t:
                    self._last_scored_t = sol.t_gps_s
                    e, nees = solution_error(sol, tr.pos_ecef_m)
                    trace = float(np.trace(sol.pos_cov_enu_m2))
                    self.scored.append((float(e @ e), trace, nees))
            uav = UavView(
                lat_deg=math.degrees(lat), lon_deg=math.degrees(lon), h_m=h,
                pos_enu_m=_vec(pos_uav), vel_enu_mps=_vec(frame.vec_ecef2enu(sol.vel_ecef_mps)),
                sigma_enu_m=_vec(sig), err_enu_m=err,
            )  # fmt: skip
        radius = float(ps.keepout_radius_m) if ps is not None else math.nan
        ugv = UgvView(mode=ugv_mode, armed=ugv_armed)
        st = companion.ugv
        if st is not None and frame is not None and np.all(np.isfinite(st.pos_ecef_m)):
            p = _vec(frame.ecef2enu(st.pos_ecef_m))
            if st.t_gps_s > self._last_ugv_t:
                self.path.append(p)
                self._last_ugv_t = st.t_gps_s
            target = None
            if ps is not None and ps.target_pos_ecef_m is not None:
                target = _vec(frame.ecef2enu(ps.target_pos_ecef_m))
            clear = math.nan
            if pos_uav is not None and math.isfinite(radius):
                clear = math.hypot(p[0] - pos_uav[0], p[1] - pos_uav[1]) - radius
            ugv = UgvView(
                pos_enu_m=p, target_enu_m=target, mode=ugv_mode, armed=ugv_armed,
                keepout_clearance_m=clear, path_enu_m=decimate_path(list(self.path)),
            )  # fmt: skip
        cnt = snap.counters
        health = snap.health
        return DashboardView(
            t_gps_s=float(sol.t_gps_s) if sol is not None else math.nan,
            elapsed_s=float(elapsed_s),
            flight_s=float(sol.t_gps_s) - self._t_first if sol is not None else math.nan,
            site=site,
            status=status,
            strategy=ps.strategy if ps is not None else self.strategy,
            keepout_radius_m=radius,
            uav=uav,
            dop=DopView(
                pdop_gnss=float(sol.pdop_gnss) if sol is not None else math.nan,
                pdop_aug=float(sol.pdop_aug) if sol is not None else math.nan,
                pdop_gnss_history=tuple(self.pdop_gnss),
                pdop_aug_history=tuple(self.pdop_aug),
            ),
            sats=_sats(snap, epoch),
            uwb=UwbView(
                range_m=float(snap.uwb_range_m),
                residual_m=float(snap.uwb_residual_m),
                test_ratio=float(snap.uwb_test_ratio),
                used=int(cnt.get("uwb_used", 0)),
                rejected=int(cnt.get("uwb_rejected", 0) + cnt.get("uwb_refused", 0)),
            ),  # fmt: skip
            ugv=ugv,
            links=links,
            rtk=_rtk(sol),
            health=HealthView(
                initialised=bool(health.get("initialised", False)),
                predict_only=bool(health.get("predict_only", False)),
                few_sats=bool(health.get("few_sats", False)),
                uwb_active=bool(health.get("uwb_active", False)),
                stale=stale,
                **self._consistency(),
            ),
        )

    def _consistency(self) -> dict:
        """The last minute's NEES figures against the truth (none without truth)."""
        if not self.scored:
            return {}
        e2, tr, nees = (np.array(c) for c in zip(*self.scored, strict=True))
        ratio = float(np.mean(e2) / np.mean(tr)) if np.mean(tr) > 0 else math.inf
        lo, hi = RATIO_RANGE
        word = (
            "consistent"
            if lo <= ratio <= hi
            else "over-cautious"
            if ratio < lo
            else "over-confident"
        )
        return {"nees_mean": float(np.mean(nees)), "nees_ratio": ratio, "consistency": word}


def _sats(snap, epoch: GnssEpoch | None) -> tuple[SatView, ...]:
    cn0 = {}
    if epoch is not None:
        cn0 = dict(zip(epoch.sat_ids, np.asarray(epoch.cn0_dbhz, float).tolist(), strict=True))
    used, gated = set(snap.sats_used), set(snap.sats_gated)
    az = np.degrees(np.asarray(snap.az_rad, float)).tolist()
    el = np.degrees(np.asarray(snap.el_rad, float)).tolist()
    ratio = np.asarray(snap.code_test_ratio, float).tolist()
    out = []
    for i, sid in enumerate(snap.sat_ids):
        state = SAT_USED if sid in used else SAT_GATED if sid in gated else SAT_UNUSED
        out.append(SatView(sid, az[i], el[i], float(cn0.get(sid, math.nan)), state, ratio[i]))
    return tuple(out)


def _rtk(sol: NavSolution | None) -> RtkView:
    """The solution's relative solution to the UGV (a single one's has no baseline)."""
    if sol is None or sol.fix_state == "single":
        return RtkView()
    b = np.asarray(sol.baseline_enu_m, dtype=float)
    base = tuple(float(x) for x in b) if np.all(np.isfinite(b)) else None
    return RtkView(sol.fix_state, float(sol.fix_ratio), int(sol.fixed_count), base)
