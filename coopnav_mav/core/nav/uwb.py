"""UWB range fusion: every range, linear in the right state, honest about curvature.

The range ``y = |d| + beta + eps``, ``d`` the UAV's position relative to the anchor's best
estimate (:mod:`.anchor`), is linear only while the relative position's uncertainty across
the line of sight is small against the range -- and it is not when GNSS is poor, exactly
when the range is needed.  A plain (iterated) EKF re-linearised at each estimate invents
cross-range information (rows in slightly different directions whose difference looks like
information the sphere does not have) and ignores a curvature bias ``|e_perp|^2 / 2 rho``
of metres.  So the curvature is a state (per anchor, ``(("anchor", id), "curv")``)::

    c_u(d) = |d| - u . d        (>= 0; u: a unit line of sight)
    y      = u . d + c_u + r + beta + eps            exactly linear in (d, c_u, r)

and the line of sight ``u`` is the estimate's, ``d_hat / |d_hat|``, at every range.  When
``u`` changes to ``u'`` the state is carried *exactly*: ``c_u'(d) = c_u(d) + (u - u') . d``
is linear, applied as ``P <- T P T^T``; so rows before and after a change of ``u`` inform
the same combination of states when the geometry is still.  The relative motion ``dd``
between ranges (the displacement the filter *propagated*, not its corrections, minus the
anchor report's change) enters through ``|d + dd| - |d|`` (:meth:`UwbFusion._carry`), its
row taken with the propagated ``dd``: the product of ``dd``'s error and the linearisation
point's is variance (:meth:`UwbFusion.displacement_cov`), or the ranges' changes under a
wandering report would read as a bearing.

``r`` (``(("anchor", id), "report")``) is what the anchor states leave of the UGV report's
error along the line of sight: the report is the UGV's fix low-passed by its navigation,
which the anchor states (the fix's own error) do not follow, and it decorrelates within
seconds (a first-order Gauss-Markov state of sigma ``uwb_report_sigma_scale`` times the
report's own accuracy along ``u`` and time constant ``uwb_anchor_decorr_s``).  Being a
state, its variance enters wherever the range does -- the update, the sphere below -- and
repeated ranges average it down only as fast as it decorrelates.

A track with a GNSS fusion is one of two kinds:

* **free** (at the start, and whenever the curvature's spread is too wide for a Gaussian):
  ``c`` starts *information-free* from the track's first range (its value is what that
  range says, its error the row's: the range is spent on defining ``c``, and the running
  filter learns nothing from it), and the motion's coupling ``(u' - p / |p|) . delta_d``
  of the carry -- a Doppler-like cross-range term that must be linearised at the estimate,
  hundreds of metres off along a three-satellite ridge -- is dropped for its variance.  So
  the running filter learns from the ranges only the motion along the line of sight and
  keeps the satellites' position.  The identity that defines ``c`` -- the sphere ``|d| = u
  . d + c`` -- is applied exactly to the running filter's Gaussian whenever the navigator
  reports (:mod:`.sphere`, :meth:`UwbFusion.sphere_terms`), never fed back;
* **tied** (the sphere's posterior, computed after each range of a free track, is narrow
  enough across the line of sight that the curvature is Gaussian: its second-order
  spread ``sqrt(v2)`` below ``uwb_tie_fraction`` of the row's own noise): that posterior is
  applied to the running filter once, and from then on ``c`` is a Gaussian state, fused
  range by range, wandering as a random walk of ``2 v2 / uwb_curv_tau_s`` (``v2`` the present
  curvature's variance) and restarted at its moments when the geometry turns (below).  A
  tied track whose curvature's spread grows past the threshold again (the satellites lost)
  goes free again from that range.

Without a GNSS fusion (the indoor UWB set) a track is a **moments** track: ``c`` starts at
the second-order moments of the curvature under the relative-position covariance
``P_rel``, mean ``tr(M P_rel) / 2`` and variance ``tr((M P_rel)^2) / 2``, ``M = (I - u u^T) /
rho`` (Gelb's second-order filter; ``uwb_curv_sigma_scale`` scales the sigma), and wanders as a
tied track does.  For tied and moments tracks, a propagated relative motion across the line
of sight beyond ``uwb_turn_sigmas`` of its uncertainty means the geometry turned: ``c``
restarts from the present curvature's moments (counted ``uwb_turns``).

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
from coopnav_mav.core.nav import sphere
from coopnav_mav.core.nav.anchor import AnchorModels, report_var_enu
from coopnav_mav.core.process import POS, VEL
from coopnav_mav.core.types import UwbRange

MIN_CURV_VAR_M2 = 1e-6
"""Floor of the curvature state's variance (a zero-variance state is singular)."""
FREE = "free"
TIED = "tied"
MOMENTS = "moments"
MIN_SATS_COUPLED = 4
"""A free track couples the carried motion's cross-range term into the state only while its
hypothesis sees this many satellites: with fewer, the running filter's position lies on a
ridge hundreds of metres long, along which no linearisation at its estimate holds."""
BELOW_ANCHOR_M = 5.0
"""A UAV more than this below its UGV is on the mirror side of the range's sphere..."""
BELOW_ANCHOR_PENALTY = 6.0
"""...which the sphere weights down by this prior penalty (-2 log odds: 20 to 1 against;
the UAV flies above its UGV; the navigator's mirror hypothesis carries the same)."""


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
    mode: str = MOMENTS  # FREE, TIED or MOMENTS (module docstring)
    # the last range's anchor terms, for the sphere at report time: the error-state
    # columns by key (an int for a core state), the map M and the white part W
    col_keys: tuple = ()
    M: np.ndarray | None = None
    W: np.ndarray | None = None
    up: np.ndarray | None = None  # the anchor's unit up vector (ECEF)


class UwbFusion:
    """Curvature states and the range update (module docstring)."""

    def __init__(self, fs, gnss=None) -> None:
        self.fs = fs
        self.gnss = gnss  # the hypothesis' GNSS fusion: with one, tracks are free or tied
        self.anchors = AnchorModels(fs)
        self.tracks: dict[int, CurvTrack] = {}
        self.residual_m = math.nan
        self.test_ratio = math.nan
        self.t_used = -math.inf
        self.fused_t: dict[int, float] = {}  # per anchor, the time of its last range fused
        self.last_range_m = math.nan
        self.p_nlos = math.nan  # the last range's probability of a blocked direct path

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
        to the range's time; :attr:`fused_t` notes it when the filter took it."""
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
        R_a = R_enu2ecef(*(float(v) for v in ecef2lla(a)[:2]))
        i_r = self._report_state(u, R_a, u_new)
        P_rel = self._p_rel(terms)
        b2, v2 = uwb_range.curvature(u_new, rho, P_rel)
        p_nlos = uwb_range.nlos_probability(c.uwb, u.rx_power_dbm, u.fp_power_dbm)
        rvar = uwb_range.noise(c.uwb, u.range_sigma_m) + uwb_range.bias(c.uwb, p_nlos)[1]
        i_b = self._bias_state(u.anchor_id)
        # a curvature spread below this is Gaussian against the row's own noise
        tie_var = c.uwb_tie_fraction**2 * (rvar + self._report_var(i_r))
        free_start = False
        if tr is None:
            tr = CurvTrack(u_new, r, fs.pos_corr_total_m.copy(), a.copy(), u.t_gps_s,
                           FREE if self.gnss is not None else MOMENTS)  # fmt: skip
            if tr.mode == FREE:
                free_start = True
            else:
                self._new_curv(key, b2, v2 * c.uwb_curv_sigma_scale**2)
        else:
            # the relative motion the filter propagated since the last range (not its
            # corrections: c depends on where the vehicles are, not on what we think)
            dd = (r - tr.r_mark) - (fs.pos_corr_total_m - tr.corr_mark) - (a - tr.a_mark)
            dt = u.t_gps_s - tr.t_gps_s
            if tr.mode == TIED and v2 > tie_var:
                tr.mode = FREE  # the curvature's spread outgrew a Gaussian: free it again
                free_start = True
                cnt["uwb_untied"] += 1
            elif tr.mode == FREE:
                _, v_perp = uwb_range.split_variance(u_new, P_rel)
                couple = (self.gnss is not None and len(self.gnss.sats) >= MIN_SATS_COUPLED
                          and v_perp < (c.uwb_couple_fraction * rho) ** 2)  # fmt: skip
                S_dd = self.displacement_cov(u, terms.W, dt, i_r is not None)
                self._carry(key, tr.u, u_new, d_hat, dd, terms, couple, P_rel, S_dd)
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
                    S_dd = self.displacement_cov(u, terms.W, dt, i_r is not None)
                    self._carry(key, tr.u, u_new, d_hat, dd, terms, True, P_rel, S_dd)
                # c wanders like a Gauss-Markov process of the present curvature's sigma
                i_c = es.index(key)
                es.P[i_c, i_c] += 2.0 * v2 * dt / c.uwb_curv_tau_s
        h_rest = uwb_range.rows(u_new, es.n, terms.cols, terms.M, None, i_b)
        if i_r is not None:
            h_rest[i_r] = 1.0
        # the radio's own noise and the anchor's white part (its bias: below)
        rvar = uwb_range.noise(c.uwb, u.range_sigma_m) + float(h_rest[POS] @ terms.W @ h_rest[POS])
        pred_rest = uwb_range.predict_state(r, a, es.x, terms.cols, terms.M, None, i_b, 0.0)
        if i_r is not None:
            pred_rest += float(es.x[i_r])
        if free_start:
            b, b_var = uwb_range.bias(c.uwb, p_nlos)
            self._diffuse_curv(key, u, u.range_m - pred_rest - b, h_rest, rvar + b_var)
        else:
            i_c = es.index(key)
            h = h_rest.copy()
            h[i_c] = 1.0
            p_nlos = self._fuse_mixture(u, h, pred_rest + float(es.x[i_c]), rvar, p_nlos)
        self.p_nlos = p_nlos
        tr.u = u_new
        tr.r_mark = fs.motion.pos_at(u.t_gps_s)
        tr.corr_mark = fs.pos_corr_total_m.copy()
        tr.a_mark = a.copy()
        tr.t_gps_s = u.t_gps_s
        nc = es.n_core
        tr.col_keys = tuple(int(i) if i < nc else es.keys[i - nc] for i in terms.cols)
        tr.M, tr.W = terms.M.copy(), terms.W.copy()
        tr.up = R_a[:, 2].copy()
        self.tracks[u.anchor_id] = tr
        if tr.mode == FREE and not free_start:
            self._tie_if_gaussian(u.anchor_id, tr, tie_var)

    # --------------------------------------------------------------------- the sphere
    def _tie_if_gaussian(self, anchor_id: int, tr: CurvTrack, tie_var: float) -> None:
        """After a free track's range: its sphere's posterior (what the next report would
        give); when the curvature's spread under it is below ``tie_var`` the posterior is
        applied to the running filter and the track is tied (module docstring)."""
        fs = self.fs
        es = fs.es
        t = self.sphere_terms(fs.motion.t, only=anchor_id)
        if not t:
            return
        Hz, W, d_hat, c_bar, u, up = t[0]
        try:
            dx, P, mu, Sig = sphere.apply(es.P, np.zeros(es.n), Hz, W, d_hat, c_bar, u, up,
                                          BELOW_ANCHOR_M, BELOW_ANCHOR_PENALTY)  # fmt: skip
        except (ValueError, np.linalg.LinAlgError):
            return
        _, v2 = uwb_range.curvature(u, float(np.linalg.norm(d_hat + mu[:3])), Sig[:3, :3])
        if v2 > tie_var:
            return
        es.P = P
        fs.feedback(dx)
        tr.mode = TIED
        fs.counters["uwb_tied"] += 1

    def free_track(self, anchor_id: int) -> bool:
        """The anchor's range track is live and free (module docstring)."""
        tr = self.tracks.get(anchor_id)
        return tr is not None and tr.mode == FREE

    def sphere_terms(self, t_gps_s: float, only: int | None = None):
        """For each live free track (or the one of anchor ``only``): ``(Hz (4, n), W (3,
        3), d_hat (3,), c_bar, u (3,), up (3,))``, what :mod:`.sphere` needs to apply the
        track's identity ``c = |d| - u . d`` to the running filter (``z = Hz x + w``: the
        relative position's error and the curvature's; ``w`` the anchor's white part,
        covariance ``W`` on the position rows).  ``d_hat`` is the relative position at the
        track's last range, the UAV's nominal moved back by the motion propagated since
        (its error is taken as unchanged over that second)."""
        fs = self.fs
        es = fs.es
        out = []
        for anchor_id, tr in self.tracks.items():
            if only is not None and anchor_id != only:
                continue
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

    # ------------------------------------------------------------------------ states
    def _report_state(self, u: UwbRange, R_a: np.ndarray, u_new: np.ndarray) -> int | None:
        """The report's error along the line of sight beyond the anchor states (module
        docstring): a Gauss-Markov state whose sigma follows the report's accuracy along
        ``u_new``; None when the report claims none (an exact anchor) or the scale is 0."""
        c = self.fs.cfg
        if c.uwb_report_sigma_scale <= 0.0 or c.uwb_anchor_mode == "off":
            return None
        u_enu = u_new @ R_a  # R_a: ENU -> ECEF at the anchor
        sig = c.uwb_report_sigma_scale * math.sqrt(float(u_enu * u_enu @ report_var_enu(u)))
        es = self.fs.es
        key = (("anchor", u.anchor_id), "report")
        if key not in es:
            if sig <= 0.0:
                return None
            es.add([key], np.zeros(1), np.array([sig * sig]),
                   np.array([c.uwb_anchor_decorr_s]), np.array([sig]))  # fmt: skip
        else:
            es.set_sigma(key, sig)
        return es.index(key)

    def _report_var(self, i_r: int | None) -> float:
        """The report state's steady-state variance (0 without one)."""
        if i_r is None:
            return 0.0
        return float(self.fs.es.sigma[i_r - self.fs.es.n_core] ** 2)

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

    def _diffuse_curv(self, key, u: UwbRange, innovation_m: float, h_rest: np.ndarray,
                      rvar: float) -> None:  # fmt: skip
        """Start a free curvature from this range with no information from it: ``c`` is
        what the range says once the rest of its row is taken out (``y - h_rest x``), its
        error the rest's and the range's own, ``delta_c = -h_rest . delta_x - eps``; so
        ``P_cc = h_rest P h_rest^T + R`` and ``P_cx = -h_rest P`` (the limit of a flat
        prior: the range is spent on ``c``, whose earlier value, if any, is forgotten).
        ``h_rest`` is the row without ``c`` in the layout before the call."""
        fs = self.fs
        es = fs.es
        if key not in es:
            es.add([key], np.zeros(1), np.ones(1), np.array([math.inf]), np.zeros(1))
            h_rest = np.append(h_rest, 0.0)
        i_c = es.index(key)
        h_rest = h_rest.copy()
        h_rest[i_c] = 0.0
        es.x[i_c] = innovation_m
        P = es.P
        hp = h_rest @ P
        row = -hp
        row[i_c] = float(hp @ h_rest) + rvar
        P[i_c, :] = row
        P[:, i_c] = row
        self.residual_m = 0.0
        self.test_ratio = 0.0
        self._taken(u)
        self.t_used = fs.motion.t

    def _taken(self, u: UwbRange) -> None:
        """The filter took range ``u`` (both filters' one place to say so)."""
        self.fs.counters["uwb_used"] += 1
        self.fused_t[u.anchor_id] = float(u.t_gps_s)

    # ------------------------------------------------------------------ range update
    def _fuse(self, u: UwbRange, h: np.ndarray, pred_m: float, rvar: float) -> None:
        """The scalar update of one range: row ``h``, prediction ``pred_m`` (both from
        :mod:`coopnav_mav.core.models.uwb_range`), variance ``rvar``, gated by
        ``gate_uwb_chi2``."""
        fs = self.fs
        c, cnt, es = fs.cfg, fs.counters, fs.es
        res = scalar_update(es.P, h, u.range_m - pred_m, rvar, c.gate_uwb_chi2)
        self.residual_m = float(res.innovation[0])
        self.test_ratio = float(res.test_ratio[0])
        fs.score(res.innovation, res.s_diag.reshape(1, 1))
        if res.accepted[0]:
            es.P = res.P
            fs.feedback(res.dx)
            self._taken(u)
            self.t_used = u.t_gps_s
        else:
            cnt["uwb_rejected"] += 1

    def _fuse_mixture(self, u: UwbRange, h: np.ndarray, pred_m: float, rvar: float,
                      p_nlos: float) -> float:  # fmt: skip
        """Fuse a range (row ``h``, prediction ``pred_m`` and white variance ``rvar`` without
        the radio's bias) whose direct path was blocked with probability ``p_nlos``: that
        probability updated by the range's own innovation (``uwb_nlos_innovation``), the
        bias mixture's mean and spread added (:func:`~coopnav_mav.core.models.uwb_range.
        bias`).  Returns the probability used."""
        c = self.fs.cfg
        if c.uwb_nlos_innovation:
            s0 = float(h @ self.fs.es.P @ h) + rvar
            p_nlos = uwb_range.nlos_posterior(c.uwb, p_nlos, u.range_m - pred_m, s0)
        b, b_var = uwb_range.bias(c.uwb, p_nlos)
        self._fuse(u, h, pred_m + b, rvar + b_var)
        self.p_nlos = p_nlos
        return p_nlos

    def displacement_cov(self, u: UwbRange, W: np.ndarray, dt: float, report: bool) -> np.ndarray:
        """Covariance (m^2, ECEF, (3, 3)) of the error of the relative motion ``dd`` a range
        is carried with over ``dt`` (s): the UAV's propagated displacement (its velocity's
        covariance times ``dt^2``), the anchor's white part at either range (``2 W``) and,
        with ``report``, the report's error beyond the anchor states per axis as the report
        state models it along the line of sight (a Gauss-Markov of the report's own
        accuracy and ``uwb_anchor_decorr_s``: ``2 sigma^2 (1 - exp(-dt / tau))``).  For a
        parked UGV its reported position's wander is all of ``dd``'s anchor part."""
        fs = self.fs
        c = fs.cfg
        S = fs.es.P[VEL, VEL] * dt * dt + 2.0 * np.asarray(W, dtype=float)
        if report and c.uwb_report_sigma_scale > 0.0 and c.uwb_anchor_mode != "off":
            a = np.asarray(u.anchor_pos_ecef_m, dtype=float)
            R_a = R_enu2ecef(*(float(v) for v in ecef2lla(a)[:2]))
            var = c.uwb_report_sigma_scale**2 * report_var_enu(u)
            var = 2.0 * var * -math.expm1(-max(dt, 0.0) / c.uwb_anchor_decorr_s)
            S = S + (R_a * var) @ R_a.T
        return 0.5 * (S + S.T)

    def _carry(self, key, u_old, u_new, d_hat, dd, terms, couple_motion: bool = True,
               P_rel: np.ndarray | None = None, S_dd: np.ndarray | None = None) -> None:  # fmt: skip
        """Carry ``c`` to the new line of sight through the relative motion ``dd``.

        ``c_u(d) = |d| - u . d``.  With the true relative vector ``d`` before and
        ``d' = d + dd`` now, exactly ``c_u'(d') = c_u(d) + (|d'| - |d|) - u . dd +
        (u - u') . d'``.  Evaluated at the estimates (``p = d_hat - dd``, the estimate of the
        earlier ``d``), with ``u' = d_hat / |d_hat|``, the nominal becomes
        ``c - (|p| - u . p)`` and the error couples as ``(u - u') . delta_d`` (the change of
        line of sight: exact) plus ``(u' - p / |p|) . delta_d`` (the motion term, linearised
        at ``p``; with ``couple_motion`` False -- a free track -- left out of the state and
        added as variance by the caller, :meth:`_motion_remainder`).  Applied as ``P <- T P
        T^T``, ``T = I + e_c w^T`` on the relative position's columns (``delta_d = delta_r +
        M delta_x_a``).

        The motion term's gradient ``u' - p / |p| ~ H dd`` (``H = (I - u u^T) / rho``, the
        Hessian of ``|d|``) is taken with the propagated ``dd``; the true motion is ``dd +
        delta_dd``, so the term carries ``delta_dd^T H delta_d`` as well: the product of
        the motion's error (covariance ``S_dd``, :meth:`displacement_cov`) and the
        linearisation point's (``P_rel``), of variance ``tr(H P_rel H S_dd)`` (the two
        independent).  It is no smaller than the first-order term itself when the vehicles
        barely move (a hovering UAV and a parked UGV whose reported position wanders by
        decimetres a second) and the estimate is tens of metres off across the line of
        sight; left out, the ranges' changes would be read as a bearing of that wander.
        It is added to ``c``'s variance, coupled or not (with ``P_rel`` and ``S_dd``)."""
        es = self.fs.es
        i_c = es.index(key)
        p = d_hat - dd
        np_ = float(np.linalg.norm(p))
        es.x[i_c] -= np_ - float(u_old @ p)
        w_d = u_old - p / np_ if couple_motion else u_old - u_new
        w = np.zeros(es.n)
        w[POS] = w_d
        w[terms.cols] += w_d @ terms.M
        P = es.P
        pw = P @ w
        row = P[i_c] + pw
        cc = P[i_c, i_c] + 2.0 * pw[i_c] + float(w @ pw)
        if P_rel is not None:
            cc += self._motion_remainder(d_hat, dd, P_rel, couple_motion)
            if S_dd is not None:
                H = _hessian_norm(d_hat - 0.5 * dd)
                cc += float(np.sum((H @ P_rel @ H) * S_dd))
        P[i_c, :] = row
        P[:, i_c] = row
        P[i_c, i_c] = cc

    def _motion_remainder(self, d_hat, dd, P_rel, coupled: bool) -> float:
        """A free curvature's variance growth (m^2) from the carried motion term ``|d'| -
        |d' - dd|`` beyond its nominal: its first-order coupling ``g = u' - p / |p|`` left
        out of the state (:meth:`_carry`), ``g^T P_rel g``, and its second-order remainder
        (Hessian ``D = H(d') - H(d' - dd)``, ``H(x) = (I - x x^T / |x|^2) / |x|``: mean
        ``tr(D P) / 2``, variance ``tr((D P)^2) / 2``, both taken as noise)."""
        p = d_hat - dd
        DP = (_hessian_norm(d_hat) - _hessian_norm(p)) @ P_rel
        m = 0.5 * float(np.trace(DP))
        q = m * m + 0.5 * float(np.sum(DP * DP.T))
        if coupled:
            return q
        g = d_hat / float(np.linalg.norm(d_hat)) - p / float(np.linalg.norm(p))
        return q + float(g @ P_rel @ g)
