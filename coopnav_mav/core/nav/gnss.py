"""GNSS fusion: every epoch's pseudoranges and carrier phases, however few the satellites.

Tightly coupled in earnest: once the filter runs, one satellite is one (or two, with its
phase) rows of information; nothing waits for four.  Per satellite the error state carries
(:mod:`coopnav_mav.core.nav.state`):

* ``(sat, "amb")``  float carrier ambiguity (m), constant; added at acquisition from
  code-minus-carrier with a diffuse prior, reset on a slip (lock flag, slip flag, a
  time-differenced phase test, or a gated phase);
* ``(sat, "mp")``   zero-elevation code multipath, first-order Gauss-Markov of the
  receiver spec's ``mp_sigma_m``/``mp_tau_s``, entering the row times the elevation
  model's factor (mode ``gm``).  The canyon's multipath (8 m, 120 s) is strongly
  correlated: as white noise the filter would average it down by ``sqrt(N)`` over N epochs
  and be badly over-confident.  Alternatives: ``inflate`` (white, variance times
  ``(1 + a)/(1 - a)``, ``a = exp(-dt/tau)``: the long-run variance of an average of a GM
  sequence; consistent but throws away most of the code) and ``white`` (the paper's naive
  model, for comparison);
* ``(sat, "pmp")``  zero-elevation phase multipath, Gauss-Markov of ``mp_phase_sigma_m`` /
  ``mp_tau_s`` (mode ``gm``).  Only millimetres, but left white it is what breaks
  consistency: the phases pin the up/clock/troposphere combination so tightly that a
  correlated error of 2-3 mm, averaged as if independent, leaves the filter several times
  over-confident within minutes (measured: mean NEES 2.7 -> 14 in open sky);
* ``(sat, "orb")``  broadcast orbit+clock error along the line of sight, shared by code and
  phase, Gauss-Markov of the spec's SISRE / ``orbit_tau_s`` (the simulator's error is a sum
  of 6-24 h sinusoids: near-constant over a run, so it must not be white either).

The predictions and the rows are the measurement models' own, the functions their
finite-difference test differentiates: :func:`~coopnav_mav.core.models.pseudorange.predict_state`
and :func:`~coopnav_mav.core.models.pseudorange.rows` for the codes,
:func:`~coopnav_mav.core.models.carrier.predict_free` (the phase without its ambiguity: the
slip test's residual), :func:`~coopnav_mav.core.models.carrier.ambiguity` and
:func:`~coopnav_mav.core.models.carrier.rows` for the phases.  The update is the gated
Joseph update of :func:`coopnav_mav.core.ekf.joseph_update` (one gate per row, named
constants).

The multipath's size is the filter's to judge, not the datasheet's: the receiver spec's
sigma is only a start (a real one is off by a factor of two either way).  Every epoch the
code rows' normalised innovation ``r = y^T S^-1 y / m`` (its mean is one when the model is
right) moves the multipath variance scale ``lambda`` (code and phase multipath together:
the same reflections) by a Robbins-Monro step on its logarithm,
``ln lambda += mp_adapt_gain (min(r, MP_ADAPT_R_MAX) - 1)``, within
``[1/MP_ADAPT_MAX, MP_ADAPT_MAX]``.  The GM states' sigma follows, and the covariance is
rescaled as if the new scale had held all along: the multipath states' block and their
cross-covariances by ``s^2 = lambda_new / lambda_old``, and the part of every other
state's covariance the multipath explains, ``P_om P_mm^-1 P_mo``, by ``s^2`` too (the
other states' error regressed on the multipath, ``o = B m + rest``: only ``B m`` grows).
Left fixed, a multipath sigma half the true one makes the building's filter three times
over-confident (mean NEES 8.7 over seeds 0-5 against a band of 1.4-5.3); twice the true
one, four times over-cautious.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core import dop, process
from coopnav_mav.core.ekf import joseph_update
from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.models import carrier, pseudorange
from coopnav_mav.core.process import VEL
from coopnav_mav.core.sensor_specs import multipath_scale
from coopnav_mav.core.types import GnssEpoch

CLOCK_JUMP_M = 1.0e4
"""A common code innovation beyond this (33 us) is a receiver clock step, not an error."""
CLOCK_STEP_MIN_ROWS = 2
"""Phase rows that must fail their gate together before their common part is taken for the
receiver clock's (:meth:`GnssFusion._clock_step`)."""
MP_ADAPT_MAX = 16.0
"""The multipath variance scale stays within ``[1/16, 16]`` (sigma a quarter to four times
the spec's)."""
MP_ADAPT_R_MAX = 10.0
"""One epoch's normalised code innovation counts at most this much (an outlier the gate
rejects must not blow the scale up)."""
MP_KINDS = ("mp", "pmp")


@dataclass(slots=True, eq=False)
class PhaseRef:
    """Last epoch's phase minus its prediction without ambiguity, per satellite, with the
    lines of sight, mapping values and multipath factors that move it when the state is
    corrected (the data-driven slip test differences it with the next epoch's)."""

    ids: tuple[str, ...]
    u: np.ndarray
    m: np.ndarray
    k: np.ndarray
    resid: np.ndarray

    @classmethod
    def empty(cls) -> PhaseRef:
        return cls((), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0))

    def lookup(self, ids: tuple[str, ...]) -> np.ndarray:
        pos = {s: j for j, s in enumerate(self.ids)}
        return np.fromiter((pos.get(s, -1) for s in ids), dtype=np.int64, count=len(ids))

    def drop(self, sat: str) -> None:
        if sat in self.ids:
            keep = np.array([s != sat for s in self.ids])
            self.ids = tuple(s for s in self.ids if s != sat)
            self.u, self.m, self.k, self.resid = (
                self.u[keep], self.m[keep], self.k[keep], self.resid[keep],
            )  # fmt: skip


@dataclass(slots=True, eq=False)
class EpochDiag:
    """Per-satellite diagnostics of the last epoch (NaN where a row was not formed)."""

    ids: tuple[str, ...]
    el: np.ndarray
    az: np.ndarray
    code_res: np.ndarray
    code_ratio: np.ndarray
    phase_res: np.ndarray
    phase_ratio: np.ndarray

    @classmethod
    def nan(cls, ids: tuple[str, ...], el: np.ndarray, az: np.ndarray) -> EpochDiag:
        n = len(ids)
        return cls(
            ids, np.asarray(el, float).copy(), np.asarray(az, float).copy(),
            *(np.full(n, np.nan) for _ in range(4)),
        )  # fmt: skip

    @classmethod
    def empty(cls) -> EpochDiag:
        return cls.nan((), np.zeros(0), np.zeros(0))


class GnssFusion:
    """Per-satellite bookkeeping and the GNSS update of one epoch (module docstring)."""

    def __init__(self, fs) -> None:
        self.fs = fs
        self.sats: tuple[str, ...] = ()
        self.pref = PhaseRef.empty()
        self.code_rejects: dict[str, int] = {}
        self.diag = EpochDiag.empty()
        self.used_ids: tuple[str, ...] = ()
        self.gated_ids: tuple[str, ...] = ()
        self.used_pos_rot: np.ndarray = np.zeros((0, 3))
        self.geom_lla: tuple[float, float, float] | None = None
        self.epoch_dt = 1.0
        self.t_epoch: float | None = None
        self.predict_only = True
        self.few_sats = False
        self.mp_scale = 1.0  # lambda: the multipath variance over the spec's (docstring)
        fs.on_feedback(self._move_phase_refs)

    # ------------------------------------------------------------------------- models
    @property
    def mp_sigma_m(self) -> float:
        """The code multipath's zero-elevation sigma the filter believes now (m)."""
        return self.fs.cfg.gnss.mp_sigma_m * math.sqrt(self.mp_scale)

    @property
    def mp_phase_sigma_m(self) -> float:
        """The phase multipath's zero-elevation sigma the filter believes now (m)."""
        return self.fs.cfg.gnss.mp_phase_sigma_m * math.sqrt(self.mp_scale)

    def _code_white_extra(self, k: np.ndarray) -> np.ndarray:
        g, mode = self.fs.cfg.gnss, self.fs.cfg.multipath_mode
        if mode == "gm":
            return np.zeros_like(k)
        var = (self.mp_sigma_m * k) ** 2
        if mode == "white":
            return var
        a = process.gm_decay(g.mp_tau_s, self.epoch_dt)
        return var * (1.0 + a) / max(1.0 - a, 1e-9)

    def _phase_mp_white(self, k: np.ndarray) -> np.ndarray:
        """The phase multipath sigma left in the white phase noise (0 when it is a state)."""
        g, mode = self.fs.cfg.gnss, self.fs.cfg.phase_multipath_mode
        if mode == "gm":
            return np.zeros_like(k)
        if mode == "white":
            return self.mp_phase_sigma_m * k
        a = process.gm_decay(g.mp_tau_s, self.epoch_dt)
        return self.mp_phase_sigma_m * k * math.sqrt((1.0 + a) / max(1.0 - a, 1e-9))

    # ------------------------------------------------------------------------- update
    def admits(self, e: GnssEpoch) -> bool:
        """Every epoch of the UAV's receiver is fused: one with no usable row predicts alone
        (``predict_only``)."""
        return True

    def update(self, e: GnssEpoch) -> None:
        """Fuse one epoch of the UAV's receiver, the motion and covariance propagated to its
        time (:meth:`coopnav_mav.core.nav.hypotheses.Hypothesis.fuse`)."""
        fs = self.fs
        c, es = fs.cfg, fs.es
        if self.t_epoch is not None and e.t_gps_s > self.t_epoch:
            self.epoch_dt = e.t_gps_s - self.t_epoch
        self.t_epoch = e.t_gps_s
        ok = (
            np.isfinite(e.pseudorange_m)
            & np.all(np.isfinite(e.sat_pos_ecef_m), axis=1)
            & np.isfinite(e.sat_clock_m)
        )
        r = fs.motion.pos_at(e.t_gps_s)
        sel = np.flatnonzero(ok)
        geom = pseudorange.geometry(e.sat_pos_ecef_m[sel], r, c.rel_humidity)
        keep = geom.el_rad >= c.el_mask_rad
        if not np.all(keep):
            sel = sel[keep]
            geom = pseudorange.geometry(e.sat_pos_ecef_m[sel], r, c.rel_humidity)
        ids = tuple(e.sat_ids[i] for i in sel)
        code = e.pseudorange_m[sel]
        satclk = e.sat_clock_m[sel]
        phase = carrier.phase_m(e.carrier_cycles[sel], e.wavelength_m[sel])
        has_phase = np.isfinite(phase) & c.use_carrier
        lock = e.lock[sel] & ~e.slip[sel]
        k_mp = multipath_scale(c.gnss.mp_el_model, geom.el_rad)
        self._sync_states(ids, code, phase, has_phase, lock, k_mp)
        n = len(ids)
        self.sats = ids
        self.few_sats = n < 4
        diag = EpochDiag.nan(ids, geom.el_rad, geom.az_rad)

        # the models' predictions (the rows below are their derivatives): the phase's
        # without its ambiguity is the slip test's residual
        y_code = code - pseudorange.predict_state(geom, satclk, ids, es.x, es, k_mp)
        resid_phase = phase - carrier.predict_free(geom, satclk, ids, es.x, es, k_mp)
        mp = pseudorange.keyed(es, es.x, ids, "mp")
        if n >= 2 and self._clock_jump(y_code):
            common = float(np.median(y_code))
            y_code = y_code - common
            resid_phase = resid_phase - common
            self.restart_phases()
            self._sync_states(ids, code, phase, has_phase, lock, k_mp)
        use_ph = has_phase & (es.indices((s, "amb") for s in ids) >= 0)
        if c.use_carrier and self.pref.ids:
            self._slip_test(ids, geom, phase, code, resid_phase, use_ph, lock, k_mp, mp)
        y_phase = resid_phase - carrier.ambiguity(es, es.x, ids)

        if n == 0:
            self._no_rows(diag)
            return
        kph = np.flatnonzero(use_ph)
        m_c, m_p = n, kph.size
        Hc, cols_c = pseudorange.rows(geom, ids, es, k_mp)
        Hp, cols_p = carrier.rows(geom, ids, es, k_mp)
        H = np.vstack((Hc, Hp[kph]))
        cols = np.unique(np.concatenate((cols_c, cols_p)))
        y = np.concatenate((y_code, y_phase[kph]))
        code_sigma = c.gnss.code_sigma_m * c.code_sigma_scale
        rvar = np.concatenate(
            (
                pseudorange.noise(geom.el_rad, code_sigma) + self._code_white_extra(k_mp),
                carrier.noise(
                    c.gnss.phase_noise_sigma_m(geom.el_rad[kph]),
                    self._phase_mp_white(k_mp[kph]),
                    m_p,
                ),
            )
        )
        if c.orbit_mode == "white":
            rvar += c.gnss.sisre_m**2
        gate = np.concatenate((np.full(m_c, c.gate_code_chi2), np.full(m_p, c.gate_phase_chi2)))
        self._clock_step(H[m_c:, cols], y[m_c:], rvar[m_c:], gate[m_c:], cols)
        Hcc = Hc[:, cols_c]
        S_code = Hcc @ es.P[np.ix_(cols_c, cols_c)] @ Hcc.T + np.diag(rvar[:m_c])
        fs.score(y_code, S_code)
        res = joseph_update(es.P, H, y, rvar, gate, cols)
        es.P = res.P
        self._adapt_multipath(y_code, S_code)
        # ambiguity-free phase residuals for next epoch's slip test, kept at the latest
        # state: the feedback hook moves them with every correction (this one and any UWB)
        kref = kph[res.accepted[m_c:]]
        self.pref = PhaseRef(
            tuple(ids[k] for k in kref), geom.u_ecef[kref], geom.tropo_map[kref], k_mp[kref],
            resid_phase[kref],
        )  # fmt: skip
        fs.feedback(res.dx)
        self._bookkeeping(res, ids, kph, m_c, diag, geom, phase, code, k_mp)

    def _adapt_multipath(self, y_code: np.ndarray, S_code: np.ndarray) -> None:
        """One step of the multipath scale from this epoch's code innovations (module
        docstring), applied to the states' sigmas and the (posterior) covariance."""
        gain = self.fs.cfg.mp_adapt_gain
        ok = np.isfinite(y_code)
        if gain <= 0.0 or not np.any(ok):
            return
        y, S = y_code[ok], S_code[np.ix_(ok, ok)]
        r = min(float(y @ np.linalg.solve(S, y)) / y.size, MP_ADAPT_R_MAX)
        new = float(np.clip(self.mp_scale * math.exp(gain * (r - 1.0)),
                            1.0 / MP_ADAPT_MAX, MP_ADAPT_MAX))  # fmt: skip
        s2, self.mp_scale = new / self.mp_scale, new
        es = self.fs.es
        keys = [k for k in es.keys if isinstance(k, tuple) and k[1] in MP_KINDS]
        if not keys:
            return
        idx = es.indices(keys)
        es.sigma[idx - es.n_core] *= math.sqrt(s2)
        es.P = rescaled(es.P, idx, s2)

    def _clock_jump(self, y_code: np.ndarray) -> bool:
        """A receiver clock step (a free-running clock re-steered by whole milliseconds is
        common in real data): every code innovation off by the same ``> CLOCK_JUMP_M``.
        The clock state takes the step (its variance grows by its square) and the phases
        restart.  Counted as ``clock_jumps``."""
        med = float(np.median(y_code))
        spread = float(np.max(np.abs(y_code - med)))
        if abs(med) < CLOCK_JUMP_M or spread > 0.1 * abs(med):
            return False
        es = self.fs.es
        es.x[process.CLK] += med
        es.P[process.CLK, process.CLK] += med * med
        self.fs.counters["clock_jumps"] = self.fs.counters.get("clock_jumps", 0) + 1
        return True

    def _clock_step(self, Hp, yp, rp, gate, cols) -> None:
        """A receiver clock's step beyond its model's (its drift's random walk at 3-4 sigma
        in one epoch: about once in a 30 min run of a TCXO) moves every phase by the same
        amount; gated row by row, each phase would fail and be taken for a slip, and every
        ambiguity -- the run's whole memory of its code-minus-carrier -- restarted.  When at
        least :data:`CLOCK_STEP_MIN_ROWS` phase rows (``Hp`` on the columns ``cols``,
        innovations ``yp``, variances ``rp``, gates ``gate``) fail and every one passes with
        their median ``d`` removed, the step is the clock's: its bias takes ``d^2`` more
        variance and its drift ``(d / dt)^2`` (the next epoch's prediction carries a drift
        step), so the update takes the step.  Counted as ``clock_steps``."""
        if yp.size < CLOCK_STEP_MIN_ROWS:
            return
        es = self.fs.es
        s = np.einsum("ij,jk,ik->i", Hp, es.P[np.ix_(cols, cols)], Hp) + rp
        d = float(np.median(yp))
        fails = yp * yp > gate * s
        if np.count_nonzero(fails) < CLOCK_STEP_MIN_ROWS or np.any((yp - d) ** 2 > gate * s):
            return
        es.P[process.CLK, process.CLK] += d * d
        es.P[process.DRIFT, process.DRIFT] += (d / self.epoch_dt) ** 2
        self.fs.counters["clock_steps"] = self.fs.counters.get("clock_steps", 0) + 1

    def _no_rows(self, diag: EpochDiag) -> None:
        cnt = self.fs.counters
        self.predict_only = True
        cnt["predict_only"] += 1
        self.diag = diag
        self.used_ids, self.gated_ids = (), ()
        self.used_pos_rot = np.zeros((0, 3))
        self.pref = PhaseRef.empty()

    def _bookkeeping(self, res, ids, kph, m_c, diag, geom, phase, code, k_mp) -> None:
        fs = self.fs
        c, es, cnt = fs.cfg, fs.es, fs.counters
        n = len(ids)
        acc_c, acc_p = res.accepted[:m_c], res.accepted[m_c:]
        cnt["gnss_updates"] += 1
        cnt["code_used"] += int(np.count_nonzero(acc_c))
        cnt["code_rejected"] += int(m_c - np.count_nonzero(acc_c))
        cnt["phase_used"] += int(np.count_nonzero(acc_p))
        cnt["phase_rejected"] += int(kph.size - np.count_nonzero(acc_p))
        diag.code_res[:] = res.innovation[:m_c]
        diag.code_ratio[:] = res.test_ratio[:m_c]
        diag.phase_res[kph] = res.innovation[m_c:]
        diag.phase_ratio[kph] = res.test_ratio[m_c:]
        self.diag = diag
        gated = np.zeros(n, dtype=bool)
        gated[~acc_c] = True
        gated[kph[~acc_p]] = True
        used = np.zeros(n, dtype=bool)
        used[acc_c] = True
        self.used_ids = tuple(ids[k] for k in np.flatnonzero(used))
        self.gated_ids = tuple(ids[k] for k in np.flatnonzero(gated))
        self.predict_only = not np.any(res.accepted)
        if self.predict_only:
            cnt["predict_only"] += 1
        self.used_pos_rot = geom.rx_pos_ecef_m + geom.u_ecef[used] * geom.range_m[used, None]
        self.geom_lla = (geom.lat_rad, geom.lon_rad, geom.h_m)
        # a gated phase is a slip until shown otherwise: restart its ambiguity
        for j in np.flatnonzero(~acc_p):
            k = kph[j]
            self._reset_amb(ids[k], phase[k], code[k], k_mp[k])
            cnt["amb_resets_gated"] += 1
        for k in range(n):
            s = ids[k]
            if acc_c[k]:
                self.code_rejects[s] = 0
                continue
            self.code_rejects[s] = self.code_rejects.get(s, 0) + 1
            if self.code_rejects[s] >= c.max_code_rejects and (s, "mp") in es:
                es.reset((s, "mp"), 0.0, self.mp_sigma_m**2)
                self.code_rejects[s] = 0

    def _slip_test(self, ids, geom, phase, code, resid_phase, use_ph, lock, k_mp, mp) -> None:
        """Data-driven slips on time-differenced phase (tracked, locked satellites)."""
        fs = self.fs
        es, cnt = fs.es, fs.counters
        j_prev = self.pref.lookup(ids)
        cont = use_ph & lock & (j_prev >= 0)
        if np.count_nonzero(cont) < 3:
            return
        kk = np.flatnonzero(cont)
        prev = self.pref.resid[j_prev[kk]]
        u = geom.u_ecef[kk]
        var = self.epoch_dt**2 * np.einsum("ij,jk,ik->i", u, es.P[VEL, VEL], u)
        var += 2.0 * carrier.noise(
            fs.cfg.gnss.phase_noise_sigma_m(geom.el_rad[kk]),
            self._phase_mp_white(k_mp[kk]),
            kk.size,
        )
        slip, _ = carrier.time_difference_slips(resid_phase[kk], prev, np.sqrt(var))
        for k in kk[slip]:
            self._reset_amb(ids[k], phase[k], code[k], k_mp[k], mp[k])
            cnt["slips_detected"] += 1

    def _sync_states(self, ids, code, phase, has_phase, lock, k_mp) -> None:
        """Remove lost satellites' states, add new ones', reset slipped ambiguities."""
        fs = self.fs
        c, es = fs.cfg, fs.es
        now = set(ids)
        lost = [s for s in self.sats if s not in now]
        if lost:
            es.remove([k for k in es.keys if isinstance(k, tuple) and k[0] in lost])
            for s in lost:
                self.code_rejects.pop(s, None)
                self.pref.drop(s)
        new_keys, x0, var0, tau, sig = [], [], [], [], []
        g = c.gnss

        def add(key, v0, sigma, tau_s, x_init=0.0):
            new_keys.append(key)
            x0.append(x_init)
            var0.append(v0)
            tau.append(tau_s)
            sig.append(sigma)

        s_mp, s_pmp = self.mp_sigma_m, self.mp_phase_sigma_m
        pm = c.phase_multipath_mode == "gm" and s_pmp > 0
        for k, s in enumerate(ids):
            if c.multipath_mode == "gm" and (s, "mp") not in es and s_mp > 0:
                add((s, "mp"), s_mp**2, s_mp, g.mp_tau_s)
            if c.orbit_mode == "gm" and (s, "orb") not in es and g.sisre_m > 0:
                add((s, "orb"), g.sisre_m**2, g.sisre_m, c.orbit_tau_s)
            if has_phase[k] and pm and (s, "pmp") not in es:
                add((s, "pmp"), s_pmp**2, s_pmp, g.mp_tau_s)
            if has_phase[k] and (s, "amb") not in es:
                a0 = float(carrier.ambiguity_init(phase[k], code[k]))
                add((s, "amb"), c.amb_init_sigma_m**2, 0.0, math.inf, a0)
        if new_keys:
            es.add(new_keys, np.array(x0), np.array(var0), np.array(tau), np.array(sig))
        prev = set(self.sats)
        for k, s in enumerate(ids):
            key = (s, "amb")
            if key not in es:
                continue
            if not has_phase[k]:
                es.remove([key, (s, "pmp")])
                self.pref.drop(s)
            elif not lock[k] and s in prev:
                i_mp = es.index((s, "mp"))
                mp = es.x[i_mp] if i_mp is not None else 0.0
                self._reset_amb(s, phase[k], code[k], k_mp[k], mp)
                fs.counters["slips_flagged"] += 1

    def _reset_amb(
        self, sat: str, phase_m: float, code_m: float, k_mp: float, mp_m: float | None = None
    ) -> None:
        es = self.fs.es
        if mp_m is None:
            i_mp = es.index((sat, "mp"))
            mp_m = es.x[i_mp] if i_mp is not None else 0.0
        x0 = float(carrier.ambiguity_init(phase_m, code_m, k_mp * mp_m))
        es.reset((sat, "amb"), x0, self.fs.cfg.amb_init_sigma_m**2)
        self.pref.drop(sat)

    def geometry_enu(self, pos_ecef_m: np.ndarray) -> np.ndarray:
        """``G`` (N, 4) of the satellites used at the last epoch, ENU at ``pos_ecef_m``
        (:func:`coopnav_mav.core.dop.geometry_matrix`, one clock column): the planner's and
        the PDOPs' view."""
        if self.used_pos_rot.shape[0] == 0:
            return np.zeros((0, 4))
        lat, lon, _ = ecef2lla(pos_ecef_m)
        d = self.used_pos_rot - pos_ecef_m
        u = d / np.linalg.norm(d, axis=1)[:, None]
        return dop.geometry_matrix(u @ R_enu2ecef(float(lat), float(lon)))

    def restart_phases(self) -> None:
        """Forget every ambiguity (and phase multipath): the next epoch re-acquires them."""
        es = self.fs.es
        es.remove([k for k in es.keys if isinstance(k, tuple) and k[1] in ("amb", "pmp")])
        self.pref = PhaseRef.empty()

    def _move_phase_refs(self, dx: np.ndarray) -> None:
        """Feedback hook: keep the slip test's residuals at the corrected state."""
        pref = self.pref
        if not pref.ids:
            return
        es = self.fs.es
        i_orb = es.indices((s, "orb") for s in pref.ids)
        i_pmp = es.indices((s, "pmp") for s in pref.ids)
        d_sat = np.where(i_orb >= 0, dx[i_orb], 0.0) + pref.k * np.where(i_pmp >= 0, dx[i_pmp], 0.0)
        pref.resid -= (
            -pref.u @ dx[process.POS] + dx[process.CLK] + pref.m * dx[process.TROPO] + d_sat
        )


def rescaled(P: np.ndarray, idx: np.ndarray, s2: float) -> np.ndarray:
    """``P`` with the states ``idx`` (``m``) scaled by ``s = sqrt(s2)`` and the rest (``o``)
    regressed on them, ``o = B m + rest`` with ``B = P_om P_mm^-1``, only ``B m`` scaled:
    ``P_mm s2``, ``P_om s2``, ``P_oo + (s2 - 1) P_om P_mm^-1 P_mo`` (the congruence
    ``T P T^T`` with ``T = [[I, (s - 1) B], [0, s I]]``, so still a covariance)."""
    rest = np.ones(P.shape[0], dtype=bool)
    rest[idx] = False
    o = np.flatnonzero(rest)  # setdiff1d's result, without its sort
    P_mm = P[np.ix_(idx, idx)]
    P_om = P[np.ix_(o, idx)]
    out = P.copy()
    out[np.ix_(o, o)] += (s2 - 1.0) * P_om @ np.linalg.solve(P_mm, P_om.T)
    out[np.ix_(o, idx)] = s2 * P_om
    out[np.ix_(idx, o)] = s2 * P_om.T
    out[np.ix_(idx, idx)] = s2 * P_mm
    return 0.5 * (out + out.T)
