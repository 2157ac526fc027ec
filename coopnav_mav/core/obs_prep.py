"""Real observations -> :class:`~coopnav_mav.core.types.GnssEpoch`, as the filter's models take them.

For each RINEX epoch (:mod:`coopnav_mav.core.rinex_obs`) and an orbit source, the output
satisfies the ``GnssEpoch`` model (``core.types``, ``core.models.pseudorange``/``carrier``)::

    pseudorange_m                = r + c dt_rx - sat_clock_m + T + eps
    carrier_cycles * wavelength_m = r + c dt_rx - sat_clock_m + T + A + eps_phi

i.e. with the ionosphere removed, because the filter's models have none:

* ``mode="L1"`` (one frequency): code ``C1``/``C1C`` (else ``P1``/``C1W``...) and phase
  ``L1``; the broadcast (Klobuchar) L1 group delay ``I`` (IS-GPS-200 20.3.3.5.2.5, the
  navigation header's alpha/beta) is removed: code ``P - I`` (the ionosphere delays it),
  phase ``lambda_1 L1 + I`` (it advances the carrier).  The satellite clock is the
  single-frequency one, ``dt_sv - TGD`` (``BroadcastEphemeris(apply_group_delay=True)``;
  with SP3 orbits, TGD comes from ``nav`` when given, else is left out -- up to ~3 m).
* ``mode="iono-free"`` (two frequencies): ``P_IF = (f1^2 P1 - f2^2 P2) / (f1^2 - f2^2)``
  with ``P1`` = ``P1``/``C1W`` (else ``C1``) and ``P2`` = ``P2``/``C2W`` (else ``C2``...), and
  the same combination of the phases in metres, ``Phi_IF``; ``carrier_cycles = Phi_IF /
  lambda_1`` and ``wavelength_m = lambda_1``, so that ``carrier_cycles * wavelength_m`` is
  ``Phi_IF`` and the L1 Doppler keeps its wavelength.  The satellite clock is the broadcast
  one as it is (its reference *is* the P1/P2 iono-free pair), as are SP3 clocks.  The
  combination triples the code noise and makes the float ambiguity non-integer.
* ``mode="auto"``: iono-free when the header lists a P(Y) code on both L1 and L2 (P1/C1W
  and P2/C2W), else L1 (C1 with P2 would carry the P1-C1 code bias into the combination).

Transmit time from the pseudorange (receiver-clock free: ``P = c (t_rx,rcv - t_tx,sv)``)::

    t_tx = t_rx,tag - P / c - dt_sv(t_tx)        (two fixed-point steps; dt_sv < 1 ms)

and the satellite state is evaluated there, in the ECEF frame of ``t_tx`` (the filter
applies the Sagnac rotation).  ``GnssEpoch.t_gps_s`` is the true reception time, the
epoch's time tag (read on the receiver's clock) minus the clock offset ``c dt_rx / c`` of
the epoch's fix (of the last fix when this one fails; the tag itself before any fix): GPS
within ~1e-8 s.  The tags of 07590920.05o are up to 5 ms off the epochs' true times (its
clock drifts 5 ms in the hour, the tags follow in 1 ms steps), arlm200b.15o's by 1.6 us;
the offset stays in the observables, where the filter's clock state belongs.

Satellites are dropped, with the reason in ``PreparedEpoch.dropped``: another system than
GPS (``"system"``), no code for the mode (``"no code"``/``"no L2"``), no ephemeris or orbit
at ``t_tx`` (``"no ephemeris"``), a broadcast record flagged unhealthy (``"unhealthy"``),
no satellite clock (``"no clock"``), or a gross code error found by the standalone fix
(``"outlier"``: after a converged fix on at least 6 satellites, the satellite with the
largest externally studentized residual is removed and the fix repeated while that
residual exceeds ``OUTLIER_T`` *and* its deleted residual -- its error against the others'
fix -- exceeds ``outlier_gate_m``).

Lock and slip per satellite with a phase: ``slip`` when the phase's LLI bit 0 is set (either
frequency for iono-free), an epoch-flag-6 record names the satellite at this epoch, the
epoch has flag 1 (power failure), or the satellite had a phase earlier but not at the
previous epoch or the epochs are more than ``max_gap_s`` apart; ``lock`` when it had a
phase at the previous epoch and no slip.

Each epoch also gets its standalone fix (:func:`coopnav_mav.core.spp.spp_batch` on the
prepared epoch: the same observables the filter sees), which also places the receiver for
the Klobuchar term (a first fix on the uncorrected code; else the previous fix, else the
header's approximate position).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from coopnav_mav.core import atmosphere, spp
from coopnav_mav.core.constants import C_MPS
from coopnav_mav.core.enums import OBS_MODES
from coopnav_mav.core.masks import DEFAULT_EL_MASK_RAD
from coopnav_mav.core.models import pseudorange
from coopnav_mav.core.orbits import BroadcastEphemeris, OrbitSource
from coopnav_mav.core.orbits.lighttime import _per_row_evaluator as per_row_evaluator
from coopnav_mav.core.rinex_obs import CycleSlipRecord, ObsEpoch, RinexObs
from coopnav_mav.core.types import GnssEpoch, StandaloneFix

F_L1_HZ = atmosphere.F_L1_HZ
F_L2_HZ = 1227.60e6
LAMBDA_L1_M = C_MPS / F_L1_HZ
LAMBDA_L2_M = C_MPS / F_L2_HZ
_G1, _G2 = F_L1_HZ**2, F_L2_HZ**2
IF_K1 = _G1 / (_G1 - _G2)
"""Iono-free weights: ``X_IF = IF_K1 X1 - IF_K2 X2`` (2.546 and 1.546 for GPS L1/L2)."""
IF_K2 = _G2 / (_G1 - _G2)

MODES = OBS_MODES
OUTLIER_T = 5.0
"""Externally studentized residual beyond which a satellite is a candidate outlier."""
OUTLIER_GATE_M = 10.0
"""...and it is excluded only when its error against the other satellites' fix (the deleted
residual) also exceeds this many metres.  Both tests hold only for gross errors: over the
two test files' 240 epochs in both modes, error-free epochs reach t = 5.1 or a deleted
residual of 15.6 m but never both, while the C1 glitches of G21 in arlm200b.15o (-19 and
-28 m at 01:11:30 and 01:12) give t = 7.6-11.7 and 18-33 m."""
MIN_SATS_FOR_EXCLUSION = 6  # with 5 the residuals cannot tell which satellite is wrong
_SLIP_MATCH_S = 1e-3  # a flag-6 record belongs to the epoch within 1 ms of its time

# GPS observables by RINEX 2 and RINEX 3 name, in order of preference
GPS_CODE_L1_SINGLE = ("C1C", "C1", "C1W", "P1", "C1P", "C1X", "C1L", "C1S")
GPS_CODE_L1_DUAL = ("C1W", "P1", "C1P", "C1C", "C1")  # P(Y) first: the clocks' reference
GPS_CODE_L2 = ("C2W", "P2", "C2P", "C2", "C2L", "C2S", "C2X", "C2D")
GPS_PHASE_L1 = ("L1C", "L1", "L1W", "L1P", "L1X", "L1L", "L1S")
GPS_PHASE_L2 = ("L2W", "L2", "L2P", "L2L", "L2S", "L2X", "L2C", "L2D")
GPS_DOPPLER_L1 = ("D1C", "D1", "D1W", "D1P", "D1X")
GPS_SNR_L1 = ("S1C", "S1", "S1W", "S1P", "S1X")
SUPPORTED_SYSTEMS = ("G",)


@dataclass(frozen=True, slots=True, eq=False)
class PreparedEpoch:
    """One epoch ready for the filter, with its standalone fix and what was set aside."""

    gnss: GnssEpoch
    fix: StandaloneFix
    mode: str  # "L1" | "iono-free"
    dropped: Mapping[str, str]  # satellite id -> reason (module docstring)
    iono_m: np.ndarray  # (N,) Klobuchar L1 delay removed from code / added to phase (0 IF)
    code_types: tuple[str, ...]  # (N,) observable(s) used, e.g. "C1" or "P1+P2"


def resolve_mode(obs_types: Sequence[str], mode: str = "auto") -> str:
    """``"L1"`` or ``"iono-free"`` for a file whose columns are ``obs_types``."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r} (use one of {', '.join(MODES)})")
    types = set(obs_types)
    has1 = bool(types.intersection(GPS_CODE_L1_SINGLE))
    has2 = bool(types.intersection(GPS_CODE_L2))
    if mode == "auto":
        # iono-free only on a P(Y) pair: the broadcast clocks refer to P1/P2, and C1 with P2
        # carries the P1-C1 code bias (ns) three-fold into the combination (07590920.05o,
        # C1+P2: 4.1 m from the station against 1.1 m on L1)
        p1 = bool(types.intersection(("P1", "C1W", "C1P")))
        return "iono-free" if p1 and has2 else "L1"
    if not has1:
        raise ValueError("the file has no GPS L1 code observable (C1/P1/C1C/...)")
    if mode == "iono-free" and not has2:
        raise ValueError("iono-free needs an L2 code (P2/C2/C2W/...); the file has none")
    return mode


def _first_finite(ep: ObsEpoch, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the first of ``names`` with a value: (values (N,), column index or -1)."""
    cols = np.array([ep.obs_types.index(n) for n in names if n in ep.obs_types], dtype=np.int64)
    n = ep.n
    if not len(cols):
        return np.full(n, np.nan), np.full(n, -1, dtype=np.int64)
    block = ep.values[:, cols]
    ok = np.isfinite(block)
    j = np.argmax(ok, axis=1)
    rows = np.arange(n)
    has = ok[rows, j]
    return np.where(has, block[rows, j], np.nan), np.where(has, cols[j], -1)


def _lli_bit0(ep: ObsEpoch, col: np.ndarray) -> np.ndarray:
    """LLI bit 0 (lost lock) of each row's chosen column (False where none)."""
    rows = np.arange(ep.n)
    lli = ep.lli[rows, np.maximum(col, 0)]
    return (col >= 0) & ((lli & 1) != 0)


def _names(ep: ObsEpoch, col: np.ndarray) -> list[str]:
    return [ep.obs_types[c] if c >= 0 else "" for c in col]


@dataclass(frozen=True, slots=True)
class _Observables:
    """The chosen observables of the supported rows, before orbits."""

    code_m: np.ndarray
    phase_m: np.ndarray
    slip_flag: np.ndarray
    doppler_hz: np.ndarray
    cn0_dbhz: np.ndarray
    code_types: list[str]
    reason: np.ndarray  # (N,) str: why a row has no usable code, "" when it has one


def _observables(ep: ObsEpoch, mode: str) -> _Observables:
    doppler, _ = _first_finite(ep, GPS_DOPPLER_L1)
    cn0, _ = _first_finite(ep, GPS_SNR_L1)
    ph1, cph1 = _first_finite(ep, GPS_PHASE_L1)
    if mode == "L1":
        code, ccode = _first_finite(ep, GPS_CODE_L1_SINGLE)
        phase = ph1 * LAMBDA_L1_M
        slip = _lli_bit0(ep, cph1)
        reason = np.where(np.isfinite(code), "", "no code")
        return _Observables(code, phase, slip, doppler, cn0, _names(ep, ccode), reason)
    p1, cp1 = _first_finite(ep, GPS_CODE_L1_DUAL)
    p2, cp2 = _first_finite(ep, GPS_CODE_L2)
    ph2, cph2 = _first_finite(ep, GPS_PHASE_L2)
    code = IF_K1 * p1 - IF_K2 * p2
    phase = IF_K1 * ph1 * LAMBDA_L1_M - IF_K2 * ph2 * LAMBDA_L2_M
    slip = _lli_bit0(ep, cph1) | _lli_bit0(ep, cph2)
    types = [f"{a}+{b}" for a, b in zip(_names(ep, cp1), _names(ep, cp2), strict=True)]
    reason = np.where(np.isfinite(p1), np.where(np.isfinite(p2), "", "no L2"), "no code")
    return _Observables(code, phase, slip, doppler, cn0, types, reason)


def studentized_residuals(res_m: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Externally studentized residuals and deleted residuals of a unit-weight fit.

    With the hat matrix ``H = G (G^T G)^-1 G^T`` and post-fit residuals ``r``, the deleted
    residual ``d_i = r_i / (1 - h_ii)`` is satellite ``i``'s error against the fit of the
    others, and ``t_i = r_i / (s_(i) sqrt(1 - h_ii))`` with
    ``s_(i)^2 = (r^T r - r_i^2 / (1 - h_ii)) / (n - p - 1)`` (floored at 1 m^2, so that an
    over-good fit of a few satellites cannot make a metre look gross)."""
    n, p = G.shape
    h = np.einsum("ij,ji->i", G, np.linalg.solve(G.T @ G, G.T))
    one_m_h = np.maximum(1.0 - h, 1e-9)
    s2 = (res_m @ res_m - res_m**2 / one_m_h) / max(n - p - 1, 1)
    s = np.sqrt(np.maximum(s2, 1.0))
    return np.abs(res_m) / (s * np.sqrt(one_m_h)), res_m / one_m_h


def _frozen(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.flags.writeable = False


class ObsPreparer:
    """Turns the epochs of one receiver, in time order, into :class:`PreparedEpoch`.

    It keeps what lock detection needs from the previous epoch, and the last fix (the
    Klobuchar term's receiver position and the next fix's starting point).  Parameters as
    :func:`prepare_epochs`."""

    def __init__(
        self,
        orbits: OrbitSource,
        mode: str,
        *,
        nav: BroadcastEphemeris | None = None,
        klobuchar: tuple[Sequence[float], Sequence[float]] | None = None,
        iono: bool = True,
        vehicle: str = "uav",
        approx_pos_ecef_m: Sequence[float] | None = None,
        max_gap_s: float = math.inf,
        el_mask_rad: float = DEFAULT_EL_MASK_RAD,
        outlier_gate_m: float = OUTLIER_GATE_M,
        slips: Iterable[CycleSlipRecord] = (),
    ) -> None:
        if mode not in ("L1", "iono-free"):
            raise ValueError(f"ObsPreparer needs mode 'L1' or 'iono-free', not {mode!r}")
        self.mode = mode
        self.vehicle = vehicle
        self.iono = iono and mode == "L1"
        self.el_mask_rad = el_mask_rad
        self.outlier_gate_m = outlier_gate_m
        self.max_gap_s = max_gap_s
        single = mode == "L1"
        self._orbits = orbits
        self._nav = nav
        self._tgd_from_nav = False
        if isinstance(orbits, BroadcastEphemeris):
            self._orbits = _with(orbits, apply_group_delay=single, exclude_unhealthy=True)
            self._any_health = (
                _with(orbits, apply_group_delay=single, exclude_unhealthy=False)
                if orbits.exclude_unhealthy
                else None
            )
            self.tgd_applied = single
        else:
            self._any_health = None
            self._tgd_from_nav = single and nav is not None
            self.tgd_applied = self._tgd_from_nav or not single
        source = "given"
        if klobuchar is None:
            header = [
                k
                for k in (getattr(orbits, "klobuchar", None), getattr(nav, "klobuchar", None))
                if k
            ]
            klobuchar = header[0] if header else None
            source = "nav header" if header else "default"
        if klobuchar is None:
            klobuchar = (atmosphere.KLOBUCHAR_DEFAULT_ALPHA, atmosphere.KLOBUCHAR_DEFAULT_BETA)
        self.iono_source = source if self.iono else "none"
        """Where the Klobuchar coefficients came from: "given", "nav header", "default" or
        "none" (iono-free, or ``iono=False``)."""
        self.klobuchar = (tuple(klobuchar[0]), tuple(klobuchar[1]))
        self._approx = (
            np.asarray(approx_pos_ecef_m, dtype=float) if approx_pos_ecef_m is not None else None
        )
        self._slips = [(s.t_gps_s, frozenset(s.sat_ids)) for s in slips]
        self._last_pos: np.ndarray | None = None
        self._last_clock_s = 0.0
        self._prev_t: float | None = None
        self._prev_phase: frozenset[str] = frozenset()
        self._ever_phase: set[str] = set()
        self._seq = 0
        self.dropped_counts: Counter[str] = Counter()

    # ------------------------------------------------------------------ orbits
    def _transmit_states(self, ids: tuple[str, ...], t_rx: float, code_m: np.ndarray):
        """States at ``t_tx = t_rx - P/c - dt_sv`` (module docstring)."""
        evaluate = per_row_evaluator(self._orbits, t_rx - 0.075, ids)
        t_tx = t_rx - code_m / C_MPS
        st = evaluate(t_tx, ids)
        for _ in range(2):
            t_tx = t_rx - code_m / C_MPS - np.where(st.valid, np.nan_to_num(st.clk_bias_s), 0.0)
            st = evaluate(t_tx, ids)
        clk = st.clk_bias_s
        if self._tgd_from_nav:
            # a satellite the navigation file lacks keeps its orbit, without TGD
            tgd = self._nav.group_delay_s(t_rx, ids)  # type: ignore[union-attr]
            clk = clk - np.nan_to_num(tgd)
        return st, clk, t_tx

    def _orbit_reason(self, ids: tuple[str, ...], t_tx: np.ndarray, st, clk) -> np.ndarray:
        """Per row, why its orbit or clock is unusable ("" when both are fine)."""
        reason = np.where(st.valid, np.where(np.isfinite(clk), "", "no clock"), "no ephemeris")
        bad = np.flatnonzero(~st.valid)
        if self._any_health is not None and len(bad):
            healthy_or_not = self._any_health.states_at(t_tx[bad], tuple(ids[i] for i in bad))
            reason[bad[healthy_or_not.valid]] = "unhealthy"
        return reason

    # ------------------------------------------------------------------ fixes
    def _fix(
        self, t: float, ids, code, sat_pos, sat_clock_m, doppler, sat_vel
    ) -> tuple[StandaloneFix, np.ndarray]:
        """Standalone fix with the exclusion of gross errors; (fix, outlier mask)."""
        out = np.zeros(len(ids), dtype=bool)
        init = self._last_pos if self._last_pos is not None else self._approx
        lam = np.full(len(ids), LAMBDA_L1_M)
        while True:
            pr = np.where(out, np.nan, code)
            b = spp.spp_batch(
                pr[None, :],
                sat_pos[None],
                sat_clock_m[None, :],
                doppler_hz=doppler[None, :],
                wavelength_m=lam,
                sat_vel_ecef_mps=sat_vel[None],
                init_pos_ecef_m=init,
                el_mask_rad=self.el_mask_rad,
            )
            fix = spp.fix_from_batch(b, 0, t, self.vehicle, ids)
            used = b.used[0]
            if fix.fix_type != spp.FIX_3D or used.sum() < MIN_SATS_FOR_EXCLUSION:
                return fix, out
            k = np.flatnonzero(used)
            geom = pseudorange.geometry(sat_pos[k], fix.pos_ecef_m)
            res = code[k] - pseudorange.predict(geom, sat_clock_m[k], fix.clock_bias_m, 0.0)
            t_stat, deleted = studentized_residuals(res, pseudorange.jacobian(geom)[:, :4])
            worst = int(np.argmax(t_stat))
            if t_stat[worst] <= OUTLIER_T or abs(deleted[worst]) <= self.outlier_gate_m:
                return fix, out
            out[k[worst]] = True

    # ------------------------------------------------------------------ epoch
    def prepare(self, ep: ObsEpoch) -> PreparedEpoch:
        """The :class:`PreparedEpoch` of one observation epoch (call in time order)."""
        t = ep.t_gps_s
        dropped: dict[str, str] = {}
        sup = np.isin([s[0] for s in ep.sat_ids], SUPPORTED_SYSTEMS)
        dropped.update((s, "system") for s, ok in zip(ep.sat_ids, sup, strict=True) if not ok)
        sub = _subset(ep, np.flatnonzero(sup))
        ob = _observables(sub, self.mode)
        k = np.flatnonzero(ob.reason == "")
        ids = tuple(sub.sat_ids[i] for i in k)
        st, clk, t_tx = self._transmit_states(ids, t, ob.code_m[k])
        reason = ob.reason.astype(object)
        reason[k] = self._orbit_reason(ids, t_tx, st, clk)
        dropped.update((s, r) for s, r in zip(sub.sat_ids, reason, strict=True) if r)
        valid = reason[k] == ""
        keep = k[valid]
        ids = tuple(sub.sat_ids[i] for i in keep)
        sat_pos = st.pos_ecef_m[valid]
        sat_vel = st.vel_ecef_mps[valid]
        sat_clock_m = C_MPS * clk[valid]
        code = ob.code_m[keep].copy()
        phase = ob.phase_m[keep].copy()
        doppler = ob.doppler_hz[keep]
        iono = np.zeros(len(ids))
        if self.iono and len(ids):
            iono = self._iono_m(t, ids, code, sat_pos, sat_clock_m, doppler, sat_vel)
            code -= iono
            phase += iono
        fix, outlier = self._fix(t, ids, code, sat_pos, sat_clock_m, doppler, sat_vel)
        dropped.update((ids[i], "outlier") for i in np.flatnonzero(outlier))
        m = ~outlier
        ids = tuple(s for s, ok in zip(ids, m, strict=True) if ok)
        if fix.fix_type == spp.FIX_3D:
            self._last_pos = fix.pos_ecef_m.copy()
            self._last_clock_s = fix.clock_bias_m / C_MPS
        # true reception time: the tag minus the receiver clock offset (GnssEpoch contract)
        t_true = t - self._last_clock_s
        fix = dataclasses.replace(fix, t_gps_s=t_true)
        code, phase, doppler, iono = code[m], phase[m], doppler[m], iono[m]
        sat_pos, sat_vel, sat_clock_m = sat_pos[m], sat_vel[m], sat_clock_m[m]
        lock, slip = self._lock_slip(ep, t, ids, np.isfinite(phase), ob.slip_flag[keep][m])
        n = len(ids)
        carrier = phase / LAMBDA_L1_M
        cn0 = ob.cn0_dbhz[keep][m]
        lam = np.full(n, LAMBDA_L1_M)
        _frozen(code, carrier, doppler, cn0, lam, lock, slip, sat_pos, sat_vel, sat_clock_m, iono)
        gnss = GnssEpoch(
            t_gps_s=float(t_true),
            vehicle=self.vehicle,
            epoch_seq=self._seq,
            sat_ids=ids,
            pseudorange_m=code,
            carrier_cycles=carrier,
            doppler_hz=doppler,
            cn0_dbhz=cn0,
            wavelength_m=lam,
            lock=lock,
            slip=slip,
            sat_pos_ecef_m=sat_pos,
            sat_vel_ecef_mps=sat_vel,
            sat_clock_m=sat_clock_m,
        )
        self._seq += 1
        self.dropped_counts.update(dropped.values())
        types = tuple(ob.code_types[i] for i in keep[m])
        return PreparedEpoch(gnss, fix, self.mode, MappingProxyType(dropped), iono, types)

    def _iono_m(self, t, ids, code, sat_pos, sat_clock_m, doppler, sat_vel) -> np.ndarray:
        """Klobuchar L1 delay per satellite at a receiver position from a first fix."""
        fix, _ = self._fix(t, ids, code, sat_pos, sat_clock_m, doppler, sat_vel)
        if fix.fix_type == spp.FIX_3D:
            r = fix.pos_ecef_m
        elif self._last_pos is not None:
            r = self._last_pos
        elif self._approx is not None:
            r = self._approx
        else:
            return np.zeros(len(ids))
        geom = pseudorange.geometry(sat_pos, r)
        alpha, beta = self.klobuchar
        return atmosphere.klobuchar_m(
            geom.lat_rad, geom.lon_rad, geom.az_rad, geom.el_rad, t, alpha, beta
        )

    def _lock_slip(
        self, ep: ObsEpoch, t: float, ids: tuple[str, ...], has_phase: np.ndarray, lli: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        flagged = next((s for ts, s in self._slips if abs(ts - t) < _SLIP_MATCH_S), frozenset())
        recorded = np.array([s in flagged for s in ids], dtype=bool)
        gap_ok = self._prev_t is not None and (t - self._prev_t) <= self.max_gap_s
        prev = np.array([gap_ok and s in self._prev_phase for s in ids], dtype=bool)
        seen = np.array([s in self._ever_phase for s in ids], dtype=bool)
        slip = has_phase & (lli | recorded | (ep.flag == 1) | (seen & ~prev))
        lock = has_phase & prev & ~slip
        now = frozenset(s for s, h in zip(ids, has_phase, strict=True) if h)
        self._prev_phase = now
        self._ever_phase |= now
        self._prev_t = t
        return lock, slip


def _with(eph: BroadcastEphemeris, **changes) -> BroadcastEphemeris:
    """The same ephemeris with other flags (shares the record tables)."""
    if all(getattr(eph, k) == v for k, v in changes.items()):
        return eph
    return dataclasses.replace(eph, **changes)


def _subset(ep: ObsEpoch, rows: np.ndarray) -> ObsEpoch:
    if len(rows) == ep.n:
        return ep
    return dataclasses.replace(
        ep,
        sat_ids=tuple(ep.sat_ids[i] for i in rows),
        values=ep.values[rows],
        lli=ep.lli[rows],
        ssi=ep.ssi[rows],
    )


def prepare_epochs(
    obs: RinexObs,
    orbits: OrbitSource,
    mode: str = "auto",
    *,
    nav: BroadcastEphemeris | None = None,
    klobuchar: tuple[Sequence[float], Sequence[float]] | None = None,
    iono: bool = True,
    vehicle: str = "uav",
    max_gap_s: float | None = None,
    el_mask_rad: float = DEFAULT_EL_MASK_RAD,
    outlier_gate_m: float = OUTLIER_GATE_M,
) -> Iterator[PreparedEpoch]:
    """The file's epochs as :class:`PreparedEpoch` in time order (module docstring).

    ``orbits``: broadcast ephemeris (RINEX nav) or precise orbit (SP3) or any
    :class:`OrbitSource`.  ``nav``: broadcast data for TGD and the Klobuchar terms when the
    orbits are not broadcast.  ``klobuchar``: (alpha, beta) overriding the navigation
    header's (the defaults of :mod:`.atmosphere` when neither has them; ``iono=False``
    leaves the ionosphere in, for comparison).  ``max_gap_s``: epochs further apart break
    phase lock (default 1.5 x the header's INTERVAL, unlimited without one).
    ``el_mask_rad`` and ``outlier_gate_m`` apply to the standalone fix and its outlier
    exclusion; the ``GnssEpoch`` keeps satellites below the mask (the filter applies its own).
    """
    resolved = resolve_mode(obs.obs_types, mode)
    hdr = obs.header
    if max_gap_s is None:
        max_gap_s = 1.5 * hdr.interval_s if math.isfinite(hdr.interval_s) else math.inf
    prep = ObsPreparer(
        orbits,
        resolved,
        nav=nav,
        klobuchar=klobuchar,
        iono=iono,
        vehicle=vehicle,
        approx_pos_ecef_m=hdr.approx_pos_ecef_m,
        max_gap_s=max_gap_s,
        el_mask_rad=el_mask_rad,
        outlier_gate_m=outlier_gate_m,
        slips=obs.slips,
    )
    order = sorted(range(len(obs.epochs)), key=lambda i: obs.epochs[i].t_gps_s)
    for i in order:
        yield prep.prepare(obs.epochs[i])


def drop_counts(prepared: Iterable[PreparedEpoch]) -> dict[str, int]:
    """Dropped satellite-epochs per reason over many epochs."""
    c: Counter[str] = Counter()
    for p in prepared:
        c.update(p.dropped.values())
    return dict(sorted(c.items()))
