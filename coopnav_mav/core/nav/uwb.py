"""UWB range fusion: every range, linear in the right state, honest about curvature.

The range ``y = |d| + beta + eps`` to the UGV, ``d = r_uav - (a - M x_a)`` the UAV's
position relative to the anchor's best estimate (:mod:`.anchor`), is linear only while the
relative position's uncertainty across the line of sight is small against the range --
and it is not when GNSS is poor, exactly when the range is needed.  Measured on the
building scenario before this module (the UWB study), two things broke a plain (iterated) EKF:

1. *Invented cross-range information.*  Re-evaluating the line of sight at every epoch's
   estimate, which wanders by metres across it, gives rows in different directions whose
   differences look like information the sphere does not have (seed 4: cross-range sigma
   34.7 -> 5.7 m in 20 s, true error 18 m).  To first order the neglected curvature terms
   of two such rows cancel that "information" exactly: it is an artefact of dropping them.
2. *Curvature bias.*  ``|e_perp|^2 / 2 rho`` is metres, persistent from epoch to epoch.

So the curvature is a state (per anchor, ``(("anchor", id), "curv")``)::

    c_u(d) = |d| - u . d        (>= 0; u: a unit line of sight)
    y      = u . d + c_u + beta + eps            exactly linear in (d, c_u)

and the line of sight ``u`` is the estimate's, ``d_hat / |d_hat|``, at every range.  When
``u`` changes to ``u'`` the state is carried *exactly*: ``c_u'(d) = c_u(d) + (u - u') . d``
is linear, applied as ``P <- T P T^T``; so rows before and after a change of ``u`` inform
the same combination of states when the geometry is still (no invented information), and
nothing is linearised about a point that may be tens of metres off.  The relative motion
``dd`` between ranges (the displacement the filter *propagated*, not its corrections, minus
the anchor report's change) enters through ``|d + dd| - |d|``, linearised at the estimate
of the earlier position (:meth:`UwbFusion._carry`).

What ``c`` starts from decides where the range's along-range information goes, and there
are two kinds of track:

* **free** (the hypothesis' receiver sees ``MIN_SATS_FREE`` satellites or more when the
  track starts): ``c`` starts flat (``FREE_CURV_VAR_M2``) and is never restarted, so the
  running filter learns from the ranges only what changes between them (the motion,
  through the carry) and its along-range knowledge stays the satellites'.  The identity
  that defines ``c`` -- the sphere ``|d| = u . d + c`` -- is applied exactly to the running
  filter's Gaussian whenever the navigator reports a solution (:mod:`.sphere`,
  :meth:`UwbFusion.sphere_terms`), and never fed back.  ``c`` wanders by what the anchor
  states leave of the UGV report's error along the line of sight (a random walk of PSD
  ``2 sigma_a^2 / uwb_anchor_decorr_s``, ``sigma_a`` from the report's hacc/vacc) and by the
  second-order remainder of the carried motion (:meth:`UwbFusion._free_wander`);
* **moments** (fewer satellites, whose running filter needs the range's along-range
  information to have a position at all; and always without a GNSS fusion, as for the
  indoor UWB set): the design below.

A moments track starts, with the first range of an anchor, at the second-order moments of
``c`` under the relative-position covariance ``P_rel``: mean ``tr(M P_rel) / 2``, variance
``tr((M P_rel)^2) / 2``, ``M = (I - u u^T) / rho`` (Gelb's second-order filter; scaled by ``uwb_curv_sigma_scale``), and then wanders
as a random walk, variance ``2 v2 dt / uwb_curv_tau_s`` per step with ``v2`` the *present*
curvature's: ``c`` is a quadratic of the cross-range error, its Gaussian prior fails in the
tail (a start three sigma off across the line of sight makes ``c`` a six-sigma value), and
the wander lets the filter recover from that at the price of some along-range information
(the UWB study's measurements: docs/filter.md, "What the UWB range buys").  When the propagated
relative motion across the line of sight exceeds ``uwb_turn_sigmas`` of its uncertainty
the geometry has turned: ``c`` restarts from the present curvature's moments instead of
being carried.

Nothing is deferred: every valid range is fused or rejected by its innovation gate
(``gate_uwb_chi2``).  ``P_rel`` is the covariance of ``r + M x_a``, the UAV's error minus
the anchor's, with their cross-covariance from the states (in the correlated model both
carry the same orbit errors), plus the anchor's white part ``W``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.ekf import scalar_update
from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.models import uwb_range
from coopnav_mav.core.nav.anchor import AnchorModels, report_var_enu
from coopnav_mav.core.process import POS
from coopnav_mav.core.types import UwbRange

MIN_CURV_VAR_M2 = 1e-6
"""Floor of the curvature state's variance (a zero-variance state is singular)."""
FREE = "free"
MOMENTS = "moments"
FREE_CURV_VAR_M2 = 1e6
"""A free track's curvature prior: flat (a kilometre's sigma against metres)."""
MIN_SATS_FREE = 4
"""Satellites the UAV's own fix needs for a track to start free (module docstring)."""


def _hessian_norm(x: np.ndarray) -> np.ndarray:
    """``d^2 |x| / dx^2 = (I - x x^T / |x|^2) / |x|`` (3, 3)."""
    n = float(np.linalg.norm(x))
    xh = x / n
    return (np.eye(3) - np.outer(xh, xh)) / n


@dataclass(slots=True, eq=False)
class CurvTrack:
    """One anchor's curvature state bookkeeping: the line of sight ``u`` it is defined
    against and the marks the relative motion is measured from."""

    u: np.ndarray  # (3,) reference line of sight, ECEF
    r_mark: np.ndarray  # UAV nominal position when last used
    corr_mark: np.ndarray  # FilterState.pos_corr_total_m then
    a_mark: np.ndarray  # the anchor report then
    t_gps_s: float
    mode: str = MOMENTS  # FREE or MOMENTS (module docstring)
    # the last range's anchor terms, for the sphere at report time: the error-state
    # columns by key (an int for a core state), the map M and the white part W
    col_keys: tuple = ()
    M: np.ndarray | None = None
    W: np.ndarray | None = None
    up: np.ndarray | None = None  # the anchor's unit up vector (ECEF), free tracks only


class UwbFusion:
    """Curvature states and the range update (module docstring)."""

    def __init__(self, fs, gnss=None) -> None:
        self.fs = fs
        self.gnss = gnss  # the hypothesis' GNSS fusion: its satellites choose a track's mode
        self.anchors = AnchorModels(fs)
        self.tracks: dict[int, CurvTrack] = {}
        self.residual_m = math.nan
        self.test_ratio = math.nan
        self.t_used = -math.inf
        self.last_range_m = math.nan

    def reset(self) -> None:
        self.tracks.clear()
        self.anchors.reset()

    def admits(self, u: UwbRange) -> bool:
        """A range with a value and an anchor (counted ``uwb_refused`` if not): the only
        ranges the hypothesis moves its motion to (:mod:`.hypotheses`) and fuses."""
        ok = math.isfinite(u.range_m) and u.range_m >= 0.0
        if not (ok and np.all(np.isfinite(u.anchor_pos_ecef_m))):
            self.fs.counters["uwb_refused"] += 1
            return False
        return True

    def update(self, u: UwbRange) -> None:
        """Fuse one range the filter :meth:`admits`, its motion and covariance propagated
        to the range's time."""
        fs = self.fs
        c, cnt = fs.cfg, fs.counters
        a = np.asarray(u.anchor_pos_ecef_m, dtype=float)
        r = fs.motion.pos_at(u.t_gps_s)
        if float(np.linalg.norm(r - a)) < uwb_range.MIN_RANGE_M:
            cnt["uwb_refused"] += 1
            return
        self.last_range_m = float(u.range_m)
        terms = self.anchors.terms(u, a)
        es = fs.es
        d_hat = uwb_range.relative_ecef(r, a, terms.M, es.x[terms.cols])
        rho = float(np.linalg.norm(d_hat))
        u_new = d_hat / rho
        key = (("anchor", u.anchor_id), "curv")
        tr = self.tracks.get(u.anchor_id)
        if tr is not None and (u.t_gps_s - tr.t_gps_s > c.anchor_stale_s or key not in es):
            tr = None
        P_rel = self._p_rel(terms)
        b2, v2 = uwb_range.curvature(u_new, rho, P_rel)
        if tr is None:
            free = self.gnss is not None and len(self.gnss.sats) >= MIN_SATS_FREE
        else:
            free = tr.mode == FREE
        # a free track's wander and its sphere's below-ground prior need the anchor's ENU
        R_a = R_enu2ecef(*(float(v) for v in ecef2lla(a)[:2])) if free else None
        if tr is None:
            if free:
                self._new_curv(key, b2, FREE_CURV_VAR_M2)
            else:
                self._new_curv(key, b2, v2 * c.uwb_curv_sigma_scale**2)
            tr = CurvTrack(u_new, r, fs.pos_corr_total_m.copy(), a.copy(), u.t_gps_s,
                           FREE if free else MOMENTS)  # fmt: skip
        else:
            # the relative motion the filter propagated since the last range (not its
            # corrections: c depends on where the vehicles are, not on what we think)
            dd = (r - tr.r_mark) - (fs.pos_corr_total_m - tr.corr_mark) - (a - tr.a_mark)
            dt = u.t_gps_s - tr.t_gps_s
            if tr.mode == FREE:
                self._carry(key, tr.u, u_new, d_hat, dd, rho, terms)
                i_c = es.index(key)
                es.P[i_c, i_c] += self._free_wander(u, R_a, u_new, d_hat, dd, P_rel, dt)
            else:
                q_dd = dd - (dd @ tr.u) * tr.u
                _, v_perp = uwb_range.split_variance(u_new, P_rel)
                if float(q_dd @ q_dd) > (c.uwb_turn_sigmas**2) * v_perp:
                    # the geometry turned by more than the line of sight is uncertain: the
                    # change of direction is real information, not a wandering estimate --
                    # start c afresh from the present curvature (a second-order EKF row)
                    self._new_curv(key, b2, v2 * c.uwb_curv_sigma_scale**2)
                    cnt["uwb_turns"] += 1
                else:
                    self._carry(key, tr.u, u_new, d_hat, dd, rho, terms)
                # c wanders like a Gauss-Markov process of the present curvature's sigma
                i_c = es.index(key)
                es.P[i_c, i_c] += 2.0 * v2 * dt / c.uwb_curv_tau_s
        i_b = self._bias_state(u.anchor_id)
        i_c = es.index(key)
        h = uwb_range.rows(u_new, es.n, terms.cols, terms.M, i_c, i_b)
        bias, bias_var = uwb_range.bias(c.uwb, u.los)
        pred = uwb_range.predict_state(r, a, es.x, terms.cols, terms.M, i_c, i_b, bias)
        self._fuse(u, h, pred, bias_var, terms)
        tr.u = u_new
        tr.r_mark = fs.motion.pos_at(u.t_gps_s)
        tr.corr_mark = fs.pos_corr_total_m.copy()
        tr.a_mark = a.copy()
        tr.t_gps_s = u.t_gps_s
        nc = es.n_core
        tr.col_keys = tuple(int(i) if i < nc else es.keys[i - nc] for i in terms.cols)
        tr.M, tr.W = terms.M.copy(), terms.W.copy()
        tr.up = R_a[:, 2].copy() if R_a is not None else None
        self.tracks[u.anchor_id] = tr

    def _free_wander(self, u: UwbRange, R_a, u_new, d_hat, dd, P_rel, dt: float) -> float:
        """A free curvature's variance growth (m^2) since the last range: what the anchor
        states leave of the report's error along the line of sight, as a random walk of
        PSD ``2 sigma_a^2 / uwb_anchor_decorr_s`` (``sigma_a^2 = u^T Sigma_report u`` from its
        hacc/vacc), plus the second-order remainder of the carried motion term ``|d'| -
        |d' - dd|`` (Hessian ``D = H(d') - H(d' - dd)``, ``H(x) = (I - x x^T / |x|^2) / |x|``:
        mean ``tr(D P) / 2``, variance ``tr((D P)^2) / 2``, both taken as noise)."""
        u_enu = u_new @ R_a  # R_a: ENU -> ECEF at the anchor
        var_enu = report_var_enu(u)
        q = 2.0 * float(u_enu * u_enu @ var_enu) / self.fs.cfg.uwb_anchor_decorr_s * dt
        DP = (_hessian_norm(d_hat) - _hessian_norm(d_hat - dd)) @ P_rel
        m = 0.5 * float(np.trace(DP))
        return q + m * m + 0.5 * float(np.sum(DP * DP.T))

    def free_track(self, anchor_id: int) -> bool:
        """The anchor's range track is live and free (module docstring)."""
        tr = self.tracks.get(anchor_id)
        return tr is not None and tr.mode == FREE

    def sphere_terms(self, t_gps_s: float):
        """For each live free track: ``(Hz (4, n), W (3, 3), d_hat (3,), c_bar, u (3,),
        up (3,))``, what :mod:`.sphere` needs to apply the track's identity ``c = |d| - u .
        d`` to the running filter (``z = Hz x + w``: the relative position's error and the
        curvature's; ``w`` the anchor's white part, covariance ``W`` on the position rows).  ``d_hat`` is the relative position at the track's
        last range, the UAV's nominal moved back by the motion propagated since (its error
        is taken as unchanged over that second)."""
        fs = self.fs
        es = fs.es
        out = []
        for anchor_id, tr in self.tracks.items():
            key = (("anchor", anchor_id), "curv")
            if tr.mode != FREE or tr.M is None or tr.up is None or key not in es:
                continue
            if t_gps_s - tr.t_gps_s > fs.cfg.anchor_stale_s:
                continue
            cols = [k if isinstance(k, int) else es.index(k) for k in tr.col_keys]
            if any(i is None for i in cols):
                continue
            cols = np.asarray(cols, dtype=np.int64)
            r_then = tr.r_mark + (fs.pos_corr_total_m - tr.corr_mark)
            d_hat = uwb_range.relative_ecef(r_then, tr.a_mark, tr.M, es.x[cols])
            i_c = es.index(key)
            Hz = np.zeros((4, es.n))
            Hz[:3, POS] = np.eye(3)
            Hz[:3, cols] += tr.M
            Hz[3, i_c] = 1.0
            out.append((Hz, tr.W, d_hat, float(es.x[i_c]), tr.u.copy(), tr.up))
        return out

    def _fuse(self, u: UwbRange, h: np.ndarray, pred_m: float, bias_var_m2: float, terms) -> None:
        """The scalar update of one range: row ``h``, prediction ``pred_m`` (both from
        :mod:`coopnav_mav.core.models.uwb_range`), gated by ``gate_uwb_chi2``."""
        fs = self.fs
        c, cnt, es = fs.cfg, fs.counters, fs.es
        rvar = uwb_range.noise(c.uwb, u.range_sigma_m, u.los) + bias_var_m2
        rvar += float(h[POS] @ terms.W @ h[POS])
        res = scalar_update(es.P, h, u.range_m - pred_m, rvar, c.gate_uwb_chi2)
        self.residual_m = float(res.innovation[0])
        self.test_ratio = float(res.test_ratio[0])
        fs.score(res.innovation, res.s_diag.reshape(1, 1))
        if res.accepted[0]:
            es.P = res.P
            fs.feedback(res.dx)
            cnt["uwb_used"] += 1
            self.t_used = u.t_gps_s
        else:
            cnt["uwb_rejected"] += 1

    def _bias_state(self, anchor_id: int) -> int | None:
        """The pair of radios' own constant range offset, when the spec asks for one."""
        sig = self.fs.cfg.uwb.bias_state_sigma_m
        if sig <= 0.0:
            return None
        es = self.fs.es
        key = (("anchor", anchor_id), "bias")
        if key not in es:
            es.add([key], np.zeros(1), np.array([sig * sig]), np.array([math.inf]), np.zeros(1))
        return es.index(key)

    def _p_rel(self, terms) -> np.ndarray:
        """Covariance of the relative position ``r + M x_a`` (UAV error minus the anchor's)
        plus the anchor's white part."""
        P = self.fs.es.P
        cols, M = terms.cols, terms.M
        P_pc = P[POS][:, cols] @ M.T
        return P[POS, POS] + P_pc + P_pc.T + M @ P[np.ix_(cols, cols)] @ M.T + terms.W

    def _new_curv(self, key, mean_m: float, var_m2: float) -> None:
        es = self.fs.es
        var = max(var_m2, MIN_CURV_VAR_M2)
        if key in es:
            es.reset(key, mean_m, var)
        else:
            es.add([key], np.array([mean_m]), np.array([var]), np.array([math.inf]), np.zeros(1))

    def _carry(self, key, u_old, u_new, d_hat, dd, rho, terms) -> None:
        """Carry ``c`` to the new line of sight through the relative motion ``dd``.

        ``c_u(d) = |d| - u . d``.  With the true relative vector ``d`` before and
        ``d' = d + dd`` now, exactly ``c_u'(d') = c_u(d) + (|d'| - |d|) - u . dd +
        (u - u') . d'``.  Evaluated at the estimates (``p = d_hat - dd``, the estimate of the
        earlier ``d``), with ``u' = d_hat / |d_hat|``, the nominal becomes
        ``c - (|p| - u . p)`` and the error couples as ``(u - p / |p|) . delta_d``: the
        change of line of sight is exact (for a still geometry the rows before and after
        inform the same combination of states); only the motion term is linearised, at
        ``p``.  Applied as ``P <- T P T^T``, ``T = I + e_c w^T`` on the relative
        position's columns (``delta_d = delta_r + M delta_x_a``)."""
        es = self.fs.es
        i_c = es.index(key)
        p = d_hat - dd
        np_ = float(np.linalg.norm(p))
        es.x[i_c] -= np_ - float(u_old @ p)
        w_d = u_old - p / np_
        w = np.zeros(es.n)
        w[POS] = w_d
        w[terms.cols] += w_d @ terms.M
        P = es.P
        pw = P @ w
        row = P[i_c] + pw
        cc = P[i_c, i_c] + 2.0 * pw[i_c] + float(w @ pw)
        P[i_c, :] = row
        P[:, i_c] = row
        P[i_c, i_c] = cc
