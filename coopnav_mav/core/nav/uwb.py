"""UWB range fusion: used whenever it arrives, first-estimate linearised, honest about curvature.

The range ``y = |r - (a - M x_a)| + beta + eps`` to a UGV the filter sees through its report
``a`` (:mod:`.anchor`) is linear only while the relative position's uncertainty across the
line of sight is small against the range -- and it is not when GNSS is poor, exactly when
the range is needed.  Two things then break a plain (iterated) EKF, both measured on the
building scenario before this module (issue #10):

1. *Invented cross-range information.*  Re-evaluating the line of sight at every epoch's
   estimate, which wanders by metres across it, gives rows in different directions; their
   differences look like information across the line of sight that the sphere does not
   have (to first order the neglected curvature terms of two such rows cancel it exactly).
   Seed 4: cross-range sigma 34.7 -> 5.7 m in 20 s, true error 18 m.
2. *Curvature bias.*  ``|e_perp|^2 / 2 rho`` is metres, persistent from epoch to epoch.

So (first-estimate Jacobians, Huang, Mourikis & Roumeliotis 2008; the linearisation point
kept consistent across epochs):

* Per anchor a *reference* relative vector ``d_ref`` is set at the iterated (MAP) point of a
  range -- on the sphere, Gauss-Newton from the prior (``N_ITER`` steps) -- and thereafter
  moved only by the relative motion the filter *propagates* (the INS's displacement, i.e.
  the nominal's change minus the position corrections, minus the anchor report's change),
  never by corrections.  Every row uses ``u_ref = d_ref / |d_ref|``: for a static geometry
  all rows share one direction and the ranges inform exactly one combination of states.
* What that neglects is one scalar: the sphere's curvature about the reference plus the tilt
  of ``u_ref`` against the line of sight at the estimate.  For a static geometry it is a
  constant (truth and reference do not move), so it is a state: ``(("anchor", id), "curv")``,
  Gauss-Markov with time constant ``uwb_curv_tau_s`` and sigma
  ``sqrt(tilt^T P_rel tilt + tr((M P_rel)^2) / 2)``, ``M = (I - u u^T) / rho`` (Gelb's
  second-order variance), re-set each epoch (and the state's variance raised to it when
  below).  The prediction is the range at the estimate plus the second-order mean
  ``tr(M P_rel) / 2``.  The along-range information therefore improves only as fast as the
  cross-range uncertainty shrinks -- which is what the sphere allows.
* The reference is re-set (a new MAP point, the curvature state reset to the new, smaller
  curvature) once the cross-range variance has shrunk by ``uwb_reref_factor^2`` since it
  was set, or when the anchor's states were dropped.  Each re-set costs one change of
  direction; rare by construction.

Nothing is deferred: every valid range is fused or rejected by its innovation gate
(``gate_uwb_chi2``).  ``P_rel`` is the covariance of ``r + M x_a``, the UAV's error minus
the anchor's, with their cross-covariance from the states (in the correlated model both
carry the same orbit errors), plus the anchor's white part ``W``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.ekf import iterated_scalar_update, scalar_update
from coopnav_mav.core.models import uwb_range
from coopnav_mav.core.nav.anchor import AnchorModels
from coopnav_mav.core.process import POS
from coopnav_mav.core.types import UwbRange

MIN_CURV_VAR_M2 = 1e-6
"""Floor of the curvature state's variance (a zero-variance state is singular)."""


@dataclass(slots=True, eq=False)
class RangeRef:
    """One anchor's linearisation reference and the marks it is propagated from."""

    d_ref: np.ndarray  # (3,) reference relative vector UAV - anchor, ECEF
    r_mark: np.ndarray  # UAV nominal position when last used
    corr_mark: np.ndarray  # FilterState.pos_corr_total_m then
    a_mark: np.ndarray  # the anchor report then
    t_gps_s: float
    v_perp_ref_m2: float  # cross-range variance when the reference was set


class UwbFusion:
    """Range references, curvature states and the range update (module docstring)."""

    def __init__(self, fs) -> None:
        self.fs = fs
        self.anchors = AnchorModels(fs)
        self.refs: dict[int, RangeRef] = {}
        self.residual_m = math.nan
        self.test_ratio = math.nan
        self.t_used = -math.inf
        self.last_range_m = math.nan

    def reset(self) -> None:
        self.refs.clear()
        self.anchors.reset()

    def update(self, u: UwbRange) -> None:
        """Fuse one range (the filter is initialised and UWB is on)."""
        fs = self.fs
        c, cnt = fs.cfg, fs.counters
        a = np.asarray(u.anchor_pos_ecef_m, dtype=float)
        if not (math.isfinite(u.range_m) and np.all(np.isfinite(a)) and u.range_m >= 0.0):
            cnt["uwb_refused"] += 1
            return
        fs.motion.advance(u.t_gps_s)
        fs.propagate()
        r = fs.motion.pos_at(u.t_gps_s)
        if float(np.linalg.norm(r - a)) < uwb_range.MIN_RANGE_M:
            cnt["uwb_refused"] += 1
            return
        self.last_range_m = float(u.range_m)
        terms = self.anchors.terms(u, a)
        es = fs.es
        cols, M = terms.cols, terms.M
        d_hat = uwb_range.relative_ecef(r, a, M, es.x[cols])
        rho = float(np.linalg.norm(d_hat))
        u_hat = d_hat / rho
        P_pc = es.P[POS][:, cols] @ M.T
        P_rel = es.P[POS, POS] + P_pc + P_pc.T + M @ es.P[np.ix_(cols, cols)] @ M.T + terms.W
        _, v_perp = uwb_range.split_variance(u_hat, P_rel)
        bias, bias_var = uwb_range.bias(c.uwb, u.los)
        radio_var = uwb_range.noise(c.uwb, u.range_sigma_m, u.los)
        b2, v2 = uwb_range.curvature(u_hat, rho, P_rel)
        v2 *= c.uwb_curv_sigma_scale**2
        key = (("anchor", u.anchor_id), "curv")
        ref = self.refs.get(u.anchor_id)
        if ref is not None and (u.t_gps_s - ref.t_gps_s > c.anchor_stale_s or key not in es):
            ref = None
        d_ref = None
        if ref is not None:
            d_ref = (
                ref.d_ref
                + (r - ref.r_mark)
                - (fs.pos_corr_total_m - ref.corr_mark)
                - (a - ref.a_mark)
            )
            if v_perp * c.uwb_reref_factor**2 < ref.v_perp_ref_m2:
                d_ref = None
                cnt["uwb_rereferenced"] += 1
        if d_ref is None:
            res, d_ref = self._reference(u, r, a, terms, b2, v2, radio_var + bias_var, bias, key)
            v_ref = v_perp
        else:
            res = self._fej(u, d_ref, u_hat, rho, terms, P_rel, b2, v2, radio_var + bias_var, bias, key)
            v_ref = ref.v_perp_ref_m2
        self.residual_m = float(res.innovation[0])
        self.test_ratio = float(res.test_ratio[0])
        fs.score(res)
        if res.accepted[0]:
            es.P = res.P
            fs.feedback(res.dx)
            cnt["uwb_used"] += 1
            self.t_used = u.t_gps_s
        else:
            cnt["uwb_rejected"] += 1
        self.refs[u.anchor_id] = RangeRef(
            d_ref, fs.motion.pos_at(u.t_gps_s), fs.pos_corr_total_m.copy(), a.copy(),
            u.t_gps_s, v_ref,
        )  # fmt: skip

    def _curv_state(self, key, var: float, reset: bool) -> int:
        es = self.fs.es
        var = max(var, MIN_CURV_VAR_M2)
        if key not in es:
            tau = self.fs.cfg.uwb_curv_tau_s
            es.add([key], np.zeros(1), np.array([var]), np.array([tau]), np.array([math.sqrt(var)]))
        elif reset:
            es.reset(key, 0.0, var)
            es.set_sigma(key, math.sqrt(var))
        else:
            es.set_sigma(key, math.sqrt(var))
            i = es.index(key)
            if es.P[i, i] < var:
                es.P[i, i] = var
        return es.index(key)

    def _reference(self, u, r, a, terms, b2, v2, rvar, bias, key):
        """(Re)set the reference at the iterated point of this range and fuse it there."""
        es = self.fs.es
        i_c = self._curv_state(key, v2, reset=True)
        cols, M, W = terms.cols, terms.M, terms.W
        x_cols = es.x[cols].copy()
        n = es.n

        def row(delta: np.ndarray) -> tuple[float, np.ndarray]:
            d = uwb_range.relative_ecef(r + delta[POS], a, M, x_cols + delta[cols])
            uu = d / float(np.linalg.norm(d))
            h = uwb_range.rows(uu, n, cols, M, i_c)
            return float(np.linalg.norm(d)) + bias + b2 + es.x[i_c] + delta[i_c], h

        d0 = uwb_range.relative_ecef(r, a, M, x_cols)
        u0 = d0 / float(np.linalg.norm(d0))
        res = iterated_scalar_update(
            es.P, row, u.range_m, rvar + float(u0 @ W @ u0), self.fs.cfg.gate_uwb_chi2,
            uwb_range.N_ITER,
        )  # fmt: skip
        if res.accepted[0]:
            d_ref = uwb_range.relative_ecef(r + res.dx[POS], a, M, x_cols + res.dx[cols])
        else:
            d_ref = d0
        return res, d_ref

    def _fej(self, u, d_ref, u_hat, rho, terms, P_rel, b2, v2, rvar, bias, key):
        """The first-estimate row along the propagated reference."""
        es = self.fs.es
        u_ref = d_ref / float(np.linalg.norm(d_ref))
        tilt = u_hat - u_ref
        k2 = self.fs.cfg.uwb_curv_sigma_scale**2
        i_c = self._curv_state(key, k2 * float(tilt @ P_rel @ tilt) + v2, reset=False)
        h = uwb_range.rows(u_ref, es.n, terms.cols, terms.M, i_c)
        pred = rho + bias + b2 + es.x[i_c]
        W = terms.W
        return scalar_update(
            es.P, h, u.range_m - pred, rvar + float(u_ref @ W @ u_ref), self.fs.cfg.gate_uwb_chi2
        )
