"""What every fusion step shares: the error state, the motion, the counters, the feedback.

Error state = truth minus estimate.  The 18 core states of :mod:`~coopnav_mav.core.process`
come first; the keyed dynamic states of :class:`~coopnav_mav.core.ekf.ErrorState` follow
(per satellite ``(sat, "amb" | "mp" | "pmp" | "orb")``, per anchor ``(("anchor", id), kind)``).
``x`` holds the nominal (total) values of the clock, troposphere and dynamic states; the INS
(or PV) nominal holds position, velocity, attitude and IMU biases.

Closed loop: :meth:`FilterState.feedback` applies a correction ``dx`` to both, after which
the error state is zero again; fusion steps that keep quantities linearised about the
nominal (the GNSS phase references, the UWB range references) register a hook that moves
them with every correction.  ``pos_corr_total_m`` sums every position correction so far:
the difference of the nominal position and this sum is the motion the filter *propagated*
(the INS's, not the updates'), which is what a first-estimate linearisation follows.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coopnav_mav.core.ekf import ErrorState
from coopnav_mav.core.process import CLK, DRIFT, POS

COUNTERS = (
    "imu",
    "imu_stale",
    "gnss_epochs",
    "gnss_updates",
    "predict_only",
    "code_used",
    "code_rejected",
    "phase_used",
    "phase_rejected",
    "slips_flagged",
    "slips_detected",
    "amb_resets_gated",
    "clock_jumps",
    "clock_steps",
    "uwb",
    "uwb_used",
    "uwb_rejected",
    "uwb_refused",
    "uwb_turns",
    "uwb_tied",
    "uwb_untied",
    "inits",
)
"""The navigator's counters (all start at zero)."""


class FilterState:
    """The running filter: ``es`` (covariance and nominals), ``motion``, ``counters``."""

    __slots__ = ("cfg", "es", "motion", "counters", "pos_corr_total_m", "score_sum", "_hooks")

    def __init__(self, cfg, es: ErrorState, motion, counters: dict[str, int]) -> None:
        self.cfg = cfg
        self.es = es
        self.motion = motion
        self.counters = counters
        self.pos_corr_total_m = np.zeros(3)
        # -2 log-likelihood of the code and UWB rows (innovation form): a hypothesis' score
        self.score_sum = 0.0
        self._hooks: list[Callable[[np.ndarray], None]] = []

    def score(self, y: np.ndarray, S: np.ndarray) -> None:
        """Add ``y^T S^-1 y + ln det S`` of one update's rows (``y`` (m,), their prior
        innovation covariance ``S`` (m, m)) to :attr:`score_sum`.

        The log-determinant is what makes hypotheses comparable: without it the one with
        the wider covariance (a mirror whose correlations were dropped) wins on smaller
        normalised innovations alone.  Only rows every hypothesis has are scored (codes and
        ranges; not phases, whose ambiguities restart in a mirror and whose first rows are
        diffuse)."""
        y = np.asarray(y, dtype=float)
        ok = np.isfinite(y)
        if not np.any(ok):
            return
        S = np.atleast_2d(np.asarray(S, dtype=float))[np.ix_(ok, ok)]
        sign, logdet = np.linalg.slogdet(S)
        if sign <= 0:
            return
        self.score_sum += float(y[ok] @ np.linalg.solve(S, y[ok])) + float(logdet)

    def on_feedback(self, hook: Callable[[np.ndarray], None]) -> None:
        self._hooks.append(hook)

    def propagate_to(self, t_gps_s: float) -> None:
        """Bring the motion to a measurement's time and apply its accumulated transition to
        the full covariance (and the clock nominal: the bias integrates the drift); every
        update runs after this (:meth:`coopnav_mav.core.nav.hypotheses.Hypothesis.fuse`)."""
        self.motion.advance(t_gps_s)
        Phi, Q, dt = self.motion.take_transition()
        if dt > 0.0:
            es = self.es
            es.propagate(Phi, Q, dt)
            es.x[CLK] += es.x[DRIFT] * dt

    def feedback(self, dx: np.ndarray) -> None:
        """Closed loop: correct the nominal motion and states; the error state is zero."""
        if not np.any(dx):
            return
        self.motion.correct(dx)
        self.es.x[CLK:] += dx[CLK:]
        self.pos_corr_total_m += dx[POS]
        for hook in self._hooks:
            hook(dx)

    def P_now(self) -> np.ndarray:
        """The covariance propagated through the transition folded so far, without touching
        the filter (reading a snapshot must not change the numbers of a run)."""
        Phi, Q, dt = self.motion.peek_transition()
        if dt <= 0.0:
            return self.es.P.copy()
        return self.es.propagated(Phi, Q, dt)
