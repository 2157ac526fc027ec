"""A rover's position relative to a base receiver of known position: the RTK filter.

State (an :class:`~coopnav_mav.core.ekf.ErrorState` whose ``x`` holds the total values):
the rover's ECEF position (:data:`POS`, m) and one single-difference ambiguity per signal
(cycles, key :func:`~coopnav_mav.core.rtk.dd_carrier.amb_key`: ``("G05", "sdamb_L1")``),
RTKLIB's parameterisation.  Per epoch, for the satellites both receivers track above the
elevation mask:

1. **Time update.**  Static: the position is constant.  Kinematic (no motion model, as
   RTKLIB's with dynamics off): the position restarts from the rover's standalone fix with
   sigma :attr:`RtkConfig.pos_sigma_m` and no correlation with the ambiguities, which carry
   over.  Ambiguities: a random walk of :attr:`RtkConfig.amb_rw_cycles_per_sqrt_s`.
2. **Slips** (:mod:`.slips`): LLI of either receiver, the geometry-free jump of either
   receiver (dual frequency), the Doppler test where Doppler is observed; a slipped
   signal's ambiguity restarts from code minus carrier (sigma
   :attr:`RtkConfig.amb_sigma_cycles`), a signal not tracked at the previous epoch by
   both receivers gets a new one, a signal no longer tracked loses its state.
3. **Measurement update** with the double-differenced code and phase of every frequency
   (:mod:`.dd_pseudorange`, :mod:`.dd_carrier`), their full DD covariances; rows with an
   innovation beyond :attr:`RtkConfig.max_innovation_m` (RTKLIB's ``rejionno``) are left
   out.  The correlated rows are whitened (``R = L L^T``; ``L^-1 H``, ``L^-1 y``) and fused
   by :func:`~coopnav_mav.core.ekf.joseph_update` without a gate.
4. **Ambiguity resolution** (:mod:`.ambiguity`): LAMBDA, ratio test, partial fixing by
   elevation, an optional external check of the fixed baseline, fix-and-hold.

The output per epoch is :class:`RtkSolution`: the fixed solution when the fix was accepted,
else the float one ("single" when fewer than four satellites are common: the rover's own
fix, unchanged).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from coopnav_mav.core import spp
from coopnav_mav.core.ekf import ErrorState, joseph_update
from coopnav_mav.core.enums import FIX_STATES
from coopnav_mav.core.masks import DEFAULT_EL_MASK_RAD
from coopnav_mav.core.rtk import dd, dd_carrier, dd_pseudorange, slips
from coopnav_mav.core.rtk.ambiguity import (
    AmbiguityResolver,
    ArConfig,
    Check,
    by_elevation,
    dd_map,
)
from coopnav_mav.core.rtk.observables import RtkEpoch

POS = slice(0, 3)
POS_COLS = np.arange(3)
SINGLE, FLOAT, FIXED = FIX_STATES
MIN_COMMON_SATS = 4
"""Fewer satellites in common cannot place the rover in 3-D: the epoch is "single"."""


@dataclass(frozen=True, slots=True)
class RtkConfig:
    """The filter's settings (module docstring); defaults are RTKLIB 2.4.3's."""

    static: bool = False
    el_mask_rad: float = float(DEFAULT_EL_MASK_RAD)
    code_sigma_a_m: float = dd_pseudorange.CODE_SIGMA_A_M
    code_sigma_b_m: float = dd_pseudorange.CODE_SIGMA_B_M
    phase_sigma_a_m: float = dd_carrier.PHASE_SIGMA_A_M
    phase_sigma_b_m: float = dd_carrier.PHASE_SIGMA_B_M
    pos_sigma_m: float = 30.0  # RTKLIB's VAR_POS
    amb_sigma_cycles: float = 30.0  # RTKLIB's stdbias
    amb_rw_cycles_per_sqrt_s: float = 1e-4  # RTKLIB's prnbias
    max_innovation_m: float = 30.0  # RTKLIB's rejionno
    gf_slip_m: float = slips.GF_SLIP_M
    ar: ArConfig = field(default_factory=ArConfig)


@dataclass(frozen=True, slots=True, eq=False)
class RtkSolution:
    """One epoch's relative solution."""

    t_gps_s: float  # the rover's reception time
    status: str  # "fixed" | "float" | "single"
    rover_pos_ecef_m: np.ndarray  # (3,)
    rover_cov_ecef_m2: np.ndarray  # (3, 3) (NaN for "single")
    baseline_ecef_m: np.ndarray  # (3,) rover minus base
    ratio: float  # the ratio test's statistic (NaN when no search ran)
    n_fixed: int  # double-difference ambiguities fixed
    n_sats: int  # satellites in common above the mask


class BaselineFilter:
    """The RTK filter of the module docstring for one rover and one base.

    ``step(rover, base)`` takes the two receivers' :class:`RtkEpoch` of one epoch (in time
    order) and returns the :class:`RtkSolution`; ``check`` is the optional external test of
    a fix (:data:`~coopnav_mav.core.rtk.ambiguity.Check`)."""

    def __init__(self, base_pos_ecef_m: np.ndarray, cfg: RtkConfig | None = None) -> None:
        self.cfg = cfg or RtkConfig()
        self.base_pos_ecef_m = np.asarray(base_pos_ecef_m, dtype=float).reshape(3)
        self.es: ErrorState | None = None
        self.resolver = AmbiguityResolver(self.cfg.ar)
        self.counters: Counter[str] = Counter()
        self._t_prev: float | None = None
        self._detectors = {who: slips.SlipDetector(self.cfg.gf_slip_m) for who in ("rover", "base")}

    # ------------------------------------------------------------------ helpers
    def _prior_position(self, rover: RtkEpoch) -> np.ndarray | None:
        fix = rover.fix
        own = fix.pos_ecef_m if fix is not None and fix.fix_type == spp.FIX_3D else None
        if self.es is None:
            return None if own is None else np.asarray(own, dtype=float)
        if self.cfg.static or own is None:
            return self.es.x[POS].copy()
        return np.asarray(own, dtype=float)

    def _slips(self, who: str, ep: RtkEpoch, rows: np.ndarray, dt: float) -> np.ndarray:
        """``(n, F)`` slips of one receiver's rows (and remember this epoch for the next)."""
        det = self._detectors[who]
        before = Counter(det.counters)
        out = det.step(ep, rows, dt)
        self.counters.update(det.counters - before)
        return out

    def _ambiguities(self, keys: list, x0: np.ndarray, slipped: np.ndarray) -> None:
        """New states for new signals, restarted ones for slips, none for lost signals."""
        es = self.es
        cfg = self.cfg
        var0 = cfg.amb_sigma_cycles**2
        present = set(keys)
        es.remove([k for k in es.keys if k not in present])
        idx = es.indices(keys)
        new = idx < 0
        for j in np.flatnonzero(~new & slipped):
            es.reset(keys[j], float(x0[j]), var0)
        self.counters["amb_reset"] += int(np.count_nonzero(~new & slipped))
        add = [keys[j] for j in np.flatnonzero(new)]
        if add:
            q = cfg.amb_rw_cycles_per_sqrt_s**2
            es.add(add, x0[new], var0, math.inf, 0.0, q)
            self.counters["amb_new"] += len(add)

    # ------------------------------------------------------------------ epoch
    def step(self, rover: RtkEpoch, base: RtkEpoch, check: Check | None = None) -> RtkSolution:
        cfg = self.cfg
        t = rover.t_gps_s
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        ids, ir, ib = dd.common_satellites(rover.sat_ids, base.sat_ids)
        slip_r = self._slips("rover", rover, ir, dt)
        slip_b = self._slips("base", base, ib, dt)
        self._t_prev = t
        prior = self._prior_position(rover)
        base_pos = self.base_pos_ecef_m
        if prior is None or len(ids) < MIN_COMMON_SATS:
            return self._single(rover, len(ids))
        pg = dd_pseudorange.geometry(
            rover.sat_pos_ecef_m[ir], base.sat_pos_ecef_m[ib], prior, base_pos
        )
        up = (pg.rover.el_rad >= cfg.el_mask_rad) & (pg.base.el_rad >= cfg.el_mask_rad)
        if np.count_nonzero(up) < MIN_COMMON_SATS:
            return self._single(rover, int(np.count_nonzero(up)))
        k = np.flatnonzero(up)
        ids = tuple(ids[i] for i in k)
        ir, ib, slip_r, slip_b = ir[k], ib[k], slip_r[k], slip_b[k]
        pg = dd_pseudorange.geometry(
            rover.sat_pos_ecef_m[ir], base.sat_pos_ecef_m[ib], prior, base_pos
        )
        freqs = rover.freqs[: len(base.freqs)]
        nf = len(freqs)
        code_sd = dd.single_difference(rover.code_m[ir, :nf], base.code_m[ib, :nf])
        phase_sd = dd.single_difference(rover.phase_cycles[ir, :nf], base.phase_cycles[ib, :nf])
        lam = rover.wavelength_m[ir, :nf]
        code_ok = np.isfinite(code_sd)
        phase_ok = np.isfinite(phase_sd) & code_ok

        # 1. time update
        if self.es is None:
            P0 = np.eye(3) * cfg.pos_sigma_m**2
            self.es = ErrorState(P0, prior)
        es = self.es
        es.propagate(np.eye(3), np.zeros((3, 3)), dt)
        if not cfg.static:
            es.P[POS, :] = 0.0
            es.P[:, POS] = 0.0
            es.P[POS, POS] = np.eye(3) * cfg.pos_sigma_m**2
            es.x[POS] = prior
        # 2. ambiguity states of this epoch's phase signals
        lay_p = dd.layout(ids, freqs, phase_ok, pg.rover.el_rad)
        keys = dd_carrier.amb_keys(lay_p)
        x0 = lay_p.gather(phase_sd) - lay_p.gather(code_sd) / lay_p.gather(lam)
        slipped = lay_p.gather(slip_r | slip_b)
        self._ambiguities(keys, x0, slipped)
        # 3. measurement update
        lay_c = dd.layout(ids, freqs, code_ok, pg.rover.el_rad)
        self._update(rover, base, ir, ib, pg, lay_c, lay_p, code_sd, phase_sd, lam)
        # 4. ambiguity resolution
        return self._resolve(t, lay_p, pg, len(ids), check)

    def _update(self, rover, base, ir, ib, pg, lay_c, lay_p, code_sd, phase_sd, lam) -> None:
        cfg = self.cfg
        es = self.es
        clk_r, clk_b = rover.sat_clock_m[ir], base.sat_clock_m[ib]
        el_r, el_b = pg.rover.el_rad, pg.base.el_rad  # at the prior position: es.x[POS]
        lam_s = lay_p.gather(lam)
        amb = es.x[es.indices(dd_carrier.amb_keys(lay_p))]
        y_c = lay_c.D @ lay_c.gather(code_sd) - dd_pseudorange.predict(pg, lay_c, clk_r, clk_b)
        y_p = lay_p.D @ (lay_p.gather(phase_sd) * lam_s) - dd_carrier.predict(
            pg, lay_p, clk_r, clk_b, lam_s, amb
        )
        H_c, _ = dd_pseudorange.rows(pg, lay_c, es, POS_COLS)
        H_p, _ = dd_carrier.rows(pg, lay_p, es, lam_s, POS_COLS)
        R_c = dd_pseudorange.noise(lay_c, el_r, el_b, cfg.code_sigma_a_m, cfg.code_sigma_b_m)
        R_p = dd_carrier.noise(lay_p, el_r, el_b, cfg.phase_sigma_a_m, cfg.phase_sigma_b_m)
        y = np.concatenate((y_c, y_p))
        H = np.vstack((H_c, H_p))
        R = np.zeros((y.size, y.size))
        R[: y_c.size, : y_c.size] = R_c
        R[y_c.size :, y_c.size :] = R_p
        ok = np.abs(y) <= cfg.max_innovation_m
        self.counters["rows_rejected"] += int(np.count_nonzero(~ok))
        if not np.any(ok):
            return
        Hw, yw = dd.whiten(H[ok], y[ok], R[np.ix_(ok, ok)])
        res = joseph_update(es.P, Hw, yw, np.ones(yw.size), gate=math.inf)
        es.x += res.dx
        es.P = res.P

    def _resolve(self, t, lay_p, pg, n_sats, check) -> RtkSolution:
        es = self.es
        T, rows = dd_map(lay_p, es)
        priority, labels = by_elevation(lay_p, rows, pg.rover.el_rad)
        B = np.zeros((3, es.n))
        B[:, POS] = np.eye(3)
        out = self.resolver.step(es.x, es.P, T, priority, labels, B, -self.base_pos_ecef_m, check)
        self.counters[f"ar_{out.status}"] += 1
        if out.hold is not None:
            H, y, r = out.hold
            res = joseph_update(es.P, H, y, r, gate=math.inf)
            es.x += res.dx
            es.P = res.P
            self.counters["ar_hold"] += 1
        if out.status == FIXED:
            pos, cov, status = out.x_fixed[POS], out.P_fixed[POS, POS], FIXED
        else:
            pos, cov, status = es.x[POS].copy(), es.P[POS, POS].copy(), FLOAT
        return RtkSolution(
            t, status, pos, cov, pos - self.base_pos_ecef_m, out.resolution.ratio, out.n_fixed,
            n_sats,
        )  # fmt: skip

    def _single(self, rover: RtkEpoch, n_sats: int) -> RtkSolution:
        self.counters["single"] += 1
        self.resolver.reset()
        fix = rover.fix
        pos = (
            np.asarray(fix.pos_ecef_m, dtype=float)
            if fix is not None and fix.fix_type == spp.FIX_3D
            else np.full(3, np.nan)
        )
        nan33 = np.full((3, 3), np.nan)
        return RtkSolution(
            rover.t_gps_s, SINGLE, pos, nan33, pos - self.base_pos_ecef_m, math.nan, 0, n_sats
        )
