"""The filter's hypotheses: every start-up root followed as its own filter, ranked by the data,
the mirror through a range's anchor, and the mixture the navigator reports.

* :class:`Hypothesis`: one filter -- a :class:`~coopnav_mav.core.nav.state.FilterState`
  with its GNSS and UWB fusion -- and its score, ``-2 log`` of the likelihood of its code
  and range rows (:meth:`~coopnav_mav.core.nav.state.FilterState.score`) plus a prior
  penalty.  :meth:`Hypothesis.fuse` is the one sensor path: the motion and the covariance
  brought to the event's time (:meth:`~coopnav_mav.core.nav.state.FilterState.propagate_to`),
  then the sensor's update; the fusion modules only update.
* :class:`HypothesisBank`: the hypotheses fed the same events, the running one first.
  :meth:`~HypothesisBank.start` makes one per start-up root (an ambiguous start -- three
  satellites and a range, whose sphere cuts the satellites' curve twice -- has two;
  :func:`~coopnav_mav.core.nav.startup.initial_solutions`; a vehicle without GNSS starts
  at its own fix), at most ``MAX_HYPOTHESES``;
  :meth:`~HypothesisBank.rank` keeps the best first, drops those the data rule out and,
  after ``HYPOTHESIS_WINDOW_S``, all but the best; :meth:`~HypothesisBank.check_mirror`
  follows the reflection through a range's anchor when the running filter falls below its
  UGV; :meth:`~HypothesisBank.report` is the reported solution: each hypothesis on its
  ranges' spheres (:mod:`.sphere`), and while several live their Gaussian sum's mean and a
  covariance that covers it.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.ekf import ErrorState
from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.nav import sphere
from coopnav_mav.core.nav.differential import DifferentialFusion, DifferentialStatus
from coopnav_mav.core.nav.gnss import GnssFusion
from coopnav_mav.core.nav.motion import InsMotion, PvMotion
from coopnav_mav.core.nav.startup import InitAttitude, initial_covariance
from coopnav_mav.core.nav.state import COUNTERS, FilterState
from coopnav_mav.core.nav.uwb import BELOW_ANCHOR_M, BELOW_ANCHOR_PENALTY, UwbFusion
from coopnav_mav.core.process import CLK, DRIFT, N_CORE, POS, VEL
from coopnav_mav.core.types import GnssEpoch, StandaloneFix, UwbRange, VehicleState

MIXED = np.r_[np.arange(N_CORE)[VEL], np.arange(N_CORE)[POS], [CLK, DRIFT]]
"""The error-state indices a mixture of hypotheses reports as its mean: velocity, position,
clock bias and drift (the other states are the running hypothesis')."""
MAX_HYPOTHESES = 3
"""Start-up solutions followed at once after an ambiguous start."""
HYPOTHESIS_MARGIN = 13.8
"""A hypothesis is dropped once its summed normalised innovations squared exceed the best
one's by this much: a likelihood ratio of exp(13.8 / 2), about 1000 to 1."""
HYPOTHESIS_WINDOW_S = 120.0
"""...and after this long only the best is kept, ambiguous or not."""
MIRROR_BELOW_M = BELOW_ANCHOR_M
"""A UAV estimated this far below its UGV starts a mirror hypothesis (``check_mirror``)."""
BELOW_GROUND_PRIOR = BELOW_ANCHOR_PENALTY
"""The prior penalty of the hypothesis below the UGV: odds of exp(3), 20 to 1, against."""
MIRROR_SIGMAS = 2.0
"""How many of its own height sigmas below the UGV (beyond ``MIRROR_BELOW_M``) the running
filter must be before its mirror is followed."""
BANK_COUNTERS = ("mirrors", "sphere_failed")


@dataclass(frozen=True, slots=True, eq=False)
class Report:
    """What the navigator reports (:meth:`HypothesisBank.report`), at now: ``dx`` the
    correction of the running hypothesis' whole error state (its spheres and, while several
    hypotheses live, the mixture's mean of the :data:`MIXED` states), ``P`` the covariance
    of the reported state, and the running hypothesis alone on its spheres (``mode_pos``,
    ``mode_P_pos``: ECEF), what a planner that needs one Gaussian plans for."""

    dx: np.ndarray
    P: np.ndarray
    mode_pos: np.ndarray
    mode_P_pos: np.ndarray


@dataclass(slots=True, eq=False)
class Hypothesis:
    """One filter followed: its state, its sensors' fusion and a prior penalty on its score."""

    fs: FilterState
    gnss: GnssFusion
    uwb: UwbFusion
    prior: float = 0.0  # a prior penalty on the score (log-likelihood ratio times -2)
    diff: DifferentialFusion | None = None  # the double differences (NavConfig.differential)

    @classmethod
    def at_root(cls, cfg, t_gps_s: float, sol, att: InitAttitude) -> Hypothesis:
        """A fresh filter at one start-up solution ``sol`` with attitude ``att``."""
        vel = sol.vel_ecef_mps if np.all(np.isfinite(sol.vel_ecef_mps)) else np.zeros(3)
        if cfg.motion == "ins":
            motion = InsMotion(cfg, t_gps_s, sol.pos_ecef_m, vel, att.q_b2e_wxyz)
        else:
            motion = PvMotion(cfg, t_gps_s, sol.pos_ecef_m, vel)
        x0 = np.zeros(N_CORE)
        x0[CLK] = sol.clock_bias_m
        x0[DRIFT] = sol.clock_drift_mps if math.isfinite(sol.clock_drift_mps) else 0.0
        es = ErrorState(initial_covariance(cfg, sol, att), x0)
        fs = FilterState(cfg, es, motion, dict.fromkeys(COUNTERS, 0))
        gnss = GnssFusion(fs)
        uwb = UwbFusion(fs, gnss if cfg.use_gnss else None)  # no receiver: moments tracks
        diff = DifferentialFusion(fs, gnss, uwb) if cfg.differential == "auto" else None
        return cls(fs, gnss, uwb, diff=diff)

    @property
    def score(self) -> float:
        return self.fs.score_sum + self.prior

    def fuse(self, ev: GnssEpoch | UwbRange) -> None:
        """The one sensor path: an event its fusion admits brings the motion and the
        covariance to its time, then updates the filter (a refused one changes nothing).
        With the differential fusion on, the UAV's epoch and its instant's ranges wait for
        the instant's end (:meth:`close_instant`)."""
        if self.diff is None or not self.diff.holds(ev):
            self._fuse_now(ev)

    def close_instant(self, t_gps_s: float) -> None:
        """The instant held by the differential fusion is complete: fuse it (or what it
        hands back, on the single-receiver path)."""
        if self.diff is not None:
            for ev in self.diff.close(t_gps_s):
                self._fuse_now(ev)

    def _fuse_now(self, ev: GnssEpoch | UwbRange) -> None:
        fusion = self.gnss if isinstance(ev, GnssEpoch) else self.uwb
        if fusion.admits(ev):
            self.fs.propagate_to(ev.t_gps_s)
            fusion.update(ev)

    def on_spheres(self) -> tuple[np.ndarray, np.ndarray, int]:
        """``(dx, P, failed)``: the correction of the whole error state and its covariance,
        both at now, with the free range tracks' spheres applied (:mod:`.sphere`: the exact
        posterior of the Gaussian and the curvature identity; never fed back), one track
        after another when there are several anchors, each on the Gaussian the last one
        left; ``failed`` counts the tracks whose sphere could not be applied.  Every state
        is conditioned together: position, velocity, attitude, clock, the sensors' states."""
        fs = self.fs
        P = fs.P_now()
        dx = np.zeros(P.shape[0])
        failed = 0
        if self.diff is not None:  # a fixed epoch: conditioned on its integers
            dx, P = self.diff.fixed_solution(P)
        for Hz, W, d_hat, c_bar, u, up in self.uwb.sphere_terms(fs.motion.t):
            try:
                dx, P, _, _ = sphere.apply(P, dx, Hz, W, d_hat, c_bar, u, up,
                                           MIRROR_BELOW_M, BELOW_GROUND_PRIOR)  # fmt: skip
            except (ValueError, np.linalg.LinAlgError):
                failed += 1
        return dx, P, failed

    def reported(self, dx: np.ndarray) -> np.ndarray:
        """The nominal of the mixed states (:data:`MIXED`) corrected by ``dx``, at now:
        velocity, position (ECEF), clock bias and drift (m, m/s)."""
        fs = self.fs
        m = fs.motion
        clk = fs.es.x[CLK] + fs.es.x[DRIFT] * m.pending_dt
        return np.concatenate((m.vel(), m.pos(), [clk, fs.es.x[DRIFT]])) + dx[MIXED]

    def mirrored(self, u: UwbRange) -> Hypothesis | None:
        """The reflection of this filter through the horizontal plane of range ``u``'s
        anchor when the filter is below it (:meth:`HypothesisBank.check_mirror`), else None.

        The reflection is a symmetry of the range, not of the satellites: the mirror keeps
        its position's (reflected) uncertainty but none of its correlations (with the clock
        above all: GNSS ties height and clock one way, which a reflection reverses); its
        clock takes the codes' mean change seen from the reflected point, and its phases
        and range tracks restart (their states were fitted to the other point)."""
        a = np.asarray(u.anchor_pos_ecef_m, dtype=float)
        lat, lon, _ = ecef2lla(a)
        up = R_enu2ecef(float(lat), float(lon))[:, 2]
        r = self.fs.motion.pos()
        d_up = float((r - a) @ up)
        margin = MIRROR_BELOW_M + MIRROR_SIGMAS * math.sqrt(float(up @ self.fs.es.P[POS, POS] @ up))
        if d_up >= -margin:
            return None
        m = copy.deepcopy(self)
        r_m = r - 2.0 * d_up * up
        Rf = np.eye(3) - 2.0 * np.outer(up, up)
        m.fs.motion.reflect(r_m, Rf)
        P = m.fs.es.P
        P_pp = Rf @ P[POS, POS] @ Rf
        P[POS, :] = 0.0
        P[:, POS] = 0.0
        P[POS, POS] = P_pp
        sats = m.gnss.used_pos_rot
        if sats.shape[0]:
            dr = np.linalg.norm(sats - r_m, axis=1) - np.linalg.norm(sats - r, axis=1)
            m.fs.es.x[CLK] -= float(np.mean(dr))
        m.gnss.restart_phases()
        m.uwb.reset()
        if m.diff is not None:
            m.diff.reset()
        return m


class HypothesisBank:
    """The hypotheses fed the same events, the running (best-scoring) one first (module
    docstring); empty until :meth:`start`.  It keeps the UGV's last GNSS epoch and fix
    (the anchor's sensor data) for hypotheses made after they arrived."""

    def __init__(self) -> None:
        self.hyps: list[Hypothesis] = []
        self.t_start: float | None = None
        self.counters = dict.fromkeys(BANK_COUNTERS, 0)
        self._ugv_epoch: GnssEpoch | None = None
        self._ugv_fix: StandaloneFix | None = None
        self.reported: tuple[tuple[np.ndarray, np.ndarray, float], ...] = ()
        """Each hypothesis as :meth:`report` last had it: (position, position covariance
        (ECEF), weight), the running one first."""
        self._ugv_state: VehicleState | None = None

    @property
    def running(self) -> Hypothesis | None:
        return self.hyps[0] if self.hyps else None

    def counters_with(self, own: dict[str, int]) -> dict[str, int]:
        """The navigator's counters (a copy): the running filter's fusion counts, the
        navigator's ``own`` event counts, the bank's and the number of hypotheses."""
        out = dict.fromkeys(COUNTERS, 0)
        if self.hyps:
            out.update(self.hyps[0].fs.counters)
        out.update(own)
        out.update(self.counters)
        out["hypotheses"] = len(self.hyps)
        return out

    def differential(self) -> DifferentialStatus:
        """The running filter's relative solution to the UGV at its last epoch
        (``single`` when the differential fusion is off or the filter not started)."""
        h = self.running
        if h is None or h.diff is None:
            return DifferentialStatus.single(h.fs.motion.t if h is not None else math.nan)
        return h.diff.status

    # ------------------------------------------------------------------------- events
    def on_ugv_epoch(self, e: GnssEpoch) -> None:
        self._ugv_epoch = e
        for h in self.hyps:
            h.uwb.anchors.on_ugv_epoch(e)
            if h.diff is not None:
                h.diff.on_ugv_epoch(e)

    def on_ugv_fix(self, fix: StandaloneFix) -> None:
        self._ugv_fix = fix
        for h in self.hyps:
            h.uwb.anchors.on_ugv_fix(fix)
            if h.diff is not None:
                h.diff.on_ugv_fix(fix)

    def on_ugv_state(self, s: VehicleState) -> None:
        """The UGV's report (its navigation solution): the base of the double differences
        in an instant without a range."""
        self._ugv_state = s
        for h in self.hyps:
            if h.diff is not None:
                h.diff.on_ugv_state(s)

    def end_instant(self, t_gps_s: float, before: bool = False) -> bool:
        """Close what the differential fusion holds up to ``t_gps_s`` (``before``: only
        instants earlier than it), then rank; True when anything was held."""
        t = t_gps_s - 1e-6 if before else t_gps_s + 1e-6
        for h in self.hyps:  # a loop, not any(generator): this runs for every IMU sample
            if h.diff is not None and h.diff.due(t):
                break
        else:
            return False
        run = self.running
        ranges = run.diff.held_ranges() if run.diff is not None and run.diff.due(t) else []
        for h in self.hyps:
            h.close_instant(t)
        for u in ranges:
            self.check_mirror(u)
        self.rank(t_gps_s)
        return True

    def imu(self, s) -> bool:
        """Mechanise one IMU sample in every hypothesis; False when it is stale."""
        fresh = True
        for h in self.hyps:
            fresh = h.fs.motion.imu(s)
        return fresh

    def fuse(self, ev: GnssEpoch | UwbRange) -> None:
        """One GNSS epoch or range through every hypothesis (:meth:`Hypothesis.fuse`), then
        a range's mirror check and the ranking."""
        for h in self.hyps:
            h.fuse(ev)
        run = self.running
        if isinstance(ev, UwbRange) and not (run.diff is not None and run.diff.holding(ev)):
            self.check_mirror(ev)  # a held range's, once its instant is fused (end_instant)
        self.rank(ev.t_gps_s)

    # ------------------------------------------------------------------------ start-up
    def start(
        self, cfg, t_gps_s: float, roots: list, events: list, attitude_at
    ) -> InitAttitude | None:
        """Start at ``t_gps_s`` from the start-up's ``roots`` (:mod:`.startup`: one
        hypothesis per distinct solution, at most ``MAX_HYPOTHESES``; an ambiguous start --
        three satellites and a range -- has two), each with its attitude ``attitude_at(root)``,
        then fuse the start's ``events`` (the held epoch and its ranges).  Returns the last
        one's attitude, or None when there is no root (the bank stays empty)."""
        roots = roots[:MAX_HYPOTHESES]
        att = None
        for sol in roots:
            att = attitude_at(sol)
            h = Hypothesis.at_root(cfg, t_gps_s, sol, att)
            if self._ugv_epoch is not None:
                h.uwb.anchors.on_ugv_epoch(self._ugv_epoch)
            if self._ugv_fix is not None:
                h.uwb.anchors.on_ugv_fix(self._ugv_fix)
            if h.diff is not None:
                for last, feed in ((self._ugv_epoch, h.diff.on_ugv_epoch),
                                   (self._ugv_fix, h.diff.on_ugv_fix),
                                   (self._ugv_state, h.diff.on_ugv_state)):  # fmt: skip
                    if last is not None:
                        feed(last)
            self.hyps.append(h)
        if not roots:
            return None
        self.t_start = t_gps_s
        for h in self.hyps:
            for ev in events:
                h.fuse(ev)
            h.close_instant(t_gps_s)
        return att

    # --------------------------------------------------------------------- the ranking
    def rank(self, t_gps_s: float) -> None:
        """With several hypotheses: the best-scoring first; drop those the data rule out
        (a score ``HYPOTHESIS_MARGIN`` above the best: odds of about ``exp(margin / 2)`` to
        one), and keep only the best after ``HYPOTHESIS_WINDOW_S``."""
        if len(self.hyps) < 2:
            return
        self.hyps.sort(key=lambda h: h.score)
        best = self.hyps[0]
        done = t_gps_s - self.t_start >= HYPOTHESIS_WINDOW_S
        self.hyps = [
            h for h in self.hyps
            if h is best or (not done and h.score - best.score < HYPOTHESIS_MARGIN)
        ]  # fmt: skip

    def check_mirror(self, u: UwbRange) -> None:
        """A range is blind to reflections of the UAV through a plane containing the anchor,
        and with the UAV flying along a street past a UGV on it (the canyon) the horizontal
        one is a real second solution: poor GNSS heights can carry the filter into it.  When
        the one running filter puts the UAV more than ``MIRROR_BELOW_M`` and ``MIRROR_SIGMAS``
        of its own height sigma below its UGV, follow the reflected state as a second
        hypothesis (:meth:`Hypothesis.mirrored`), the one below ground carrying a prior
        penalty (``BELOW_GROUND_PRIOR``: the UAV flies above the UGV), and let the data
        decide (:meth:`rank`).  The sigma matters on a free range track (:mod:`.uwb`), whose
        sphere carries the below-ground prior when the solution is reported while the
        running filter's height is the satellites' (tens of metres off in the building), and
        on a tied track in the canyon, where a height a few metres below the UGV's plane is
        within its uncertainty (without it, every return to one hypothesis there spawned the
        next mirror: hundreds in a run)."""
        if len(self.hyps) != 1 or not np.all(np.isfinite(u.anchor_pos_ecef_m)):
            return
        h = self.hyps[0]
        m = h.mirrored(u)
        if m is None:
            return
        h.prior += BELOW_GROUND_PRIOR
        self.hyps.append(m)
        self.t_start = u.t_gps_s
        self.counters["mirrors"] += 1

    # -------------------------------------------------------------------- the mixture
    def weights(self) -> np.ndarray:
        """Posterior probabilities of the hypotheses (running filter first): ``w_i`` in
        proportion to ``exp(-score_i / 2)``, the scores being -2 log-likelihoods."""
        sc = np.array([h.score for h in self.hyps])
        if sc.size == 0:
            return sc
        w = np.exp(-0.5 * (sc - sc.min()))
        return w / w.sum()

    def report(self) -> Report:
        """The reported solution (:class:`Report`), propagated to now and on the ranges'
        spheres (:meth:`Hypothesis.on_spheres`).  With one hypothesis, its own.  While
        several live, the mixed states (:data:`MIXED`: velocity, position, clock) are their
        mixture's mean ``sum w_i x_i`` (the minimum-mean-square estimate of a Gaussian sum;
        the best alone would jump between two solutions tens of metres apart as their
        scores trade places) and their block of ``P`` grows to cover the mixture's
        covariance ``sum w_i (P_i + (x_i - x)(x_i - x)^T)``: the running hypothesis' ``P``
        plus the positive part of the difference, so ``P`` stays a covariance (the other
        states are the running hypothesis')."""
        rep = []
        for h in self.hyps:
            dx, P, failed = h.on_spheres()
            self.counters["sphere_failed"] += failed
            rep.append((h, dx, P))
        w = self.weights()
        # each hypothesis alone on its spheres, for a keep-out that must allow for them all
        self.reported = tuple(
            (h.fs.motion.pos() + d[POS], Pi[POS, POS].copy(), float(wi))
            for (h, d, Pi), wi in zip(rep, w, strict=True)
        )
        _, dx, P = rep[0]
        mode_pos, mode_P = self.reported[0][:2]
        if len(rep) < 2:
            return Report(dx, P, mode_pos, mode_P)
        X = np.array([h.reported(d) for h, d, _ in rep])
        mean = w @ X
        dX = X - mean
        mix = np.einsum("i,ij,ik->jk", w, dX, dX)
        for wi, (_, _, Pi) in zip(w, rep, strict=True):
            mix += wi * Pi[np.ix_(MIXED, MIXED)]
        lam, V = np.linalg.eigh(mix - P[np.ix_(MIXED, MIXED)])
        P[np.ix_(MIXED, MIXED)] += (V * np.maximum(lam, 0.0)) @ V.T
        dx = dx.copy()
        dx[MIXED] += mean - X[0]
        return Report(dx, P, mode_pos, mode_P)
