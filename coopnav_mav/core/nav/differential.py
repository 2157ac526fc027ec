"""Differential positioning between the vehicles: the UGV's receiver as a moving base.

When the UGV's raw GNSS of an epoch arrives (its :class:`~coopnav_mav.core.types.GnssEpoch`
on the UGV's link), the UAV's epoch of the same instant is fused as double differences
against it (:mod:`coopnav_mav.core.rtk`): the satellites' orbit and clock errors and the
atmosphere cancel, both receivers' clocks cancel, and the carrier -- once its integers are
known -- takes the code multipath out of the relative vector ``d = r_uav - b_ugv``.

Measurements of one epoch, in one update (their noises correlate through the reference
satellite and through the UGV's report), rows on the navigator's error state:

* double-differenced code on the first band and carrier on every band both receivers
  track (:mod:`~coopnav_mav.core.rtk.dd_pseudorange`, :mod:`~coopnav_mav.core.rtk.dd_carrier`),
  on the UAV's position ``POS`` and, through the anchor model ``M`` of
  :mod:`coopnav_mav.core.nav.anchor`, on the UGV report's error states: the base's true
  position is its report ``a - M x_a - w``.  ``w``, the report's white part (covariance
  ``W``), is a state for the epoch (added, used by every row of the epoch, removed): a
  white error added to each row's noise would blur the carrier's millimetres by the
  report's metre; as a state the rows pin ``d`` and leave ``w`` to the absolute position.
  So the UAV's absolute position is the UGV's (its report and error states) plus the
  relative vector, both covariances carried;
* per satellite the correlated errors as states: the UAV's code multipath (the
  single-receiver filter's own ``(sat, "mp")``, the same error in both rows), the UGV's
  ``(sat, "ugv_mp")`` and, per signal, the single difference of both receivers' phase
  multipath ``(sat, "sdpmp_L1")`` (Gauss-Markov, both variances, the longer correlation
  time), the single-difference ambiguity ``(sat, "sdamb_L1")`` in cycles (RTKLIB's
  parameterisation: a change of reference satellite changes no state), new at
  acquisition and restarted on a slip (the receiver's lost-lock flag, the geometry-free
  jump on two bands, the Doppler test: :class:`~coopnav_mav.core.rtk.slips.SlipDetector`,
  either receiver) or a gated phase row;
* the UWB range of the instant on the same relative vector, ``y = |d| + beta + eps``,
  linearised at the estimate with its second-order moments (``tr(M_c P_d) / 2`` added to
  the prediction, ``tr((M_c P_d)^2) / 2`` to the noise, :func:`~coopnav_mav.core.models.
  uwb_range.curvature`): the double differences hold ``d`` to decimetres or better, so
  the curvature is millimetres and the range's along-range information goes into the
  running filter -- which the float ambiguities need.  (The single-receiver filter's free
  range tracks, :mod:`.uwb`, keep that information out of the running filter and apply it
  as the sphere when a solution is reported; in differential epochs the range is fused
  here and those tracks end, so no range is counted twice.)

The UAV's own code rows stay (:mod:`.gnss`, with its phases left out: the carrier is in
the double differences, and the same phase in both would count its noise twice): they
keep the receiver's clock, the troposphere and the satellites' orbit states observed, which
the anchor's correlated model shares (measured with and without them:
``docs/filter.md``).

Integer ambiguities (:mod:`coopnav_mav.core.rtk.ambiguity`): after the update the double
differences of the single-difference states are resolved by LAMBDA with the ratio test
(``ar_ratio``) and the bootstrapped success rate (``ar_min_success_rate``), partial fixing by
elevation, the fix refused when the epoch's range disagrees with the fixed baseline by
more than 3 sigma (``ar_range_check``) or when the fixed baseline's own 3-D sigma exceeds
``ar_fixed_sigma_m`` (the integers right, the geometry too poor for centimetres: four
satellites under a phase multipath of a centimetre); after ten consecutive fixes they are held
(``ar_hold``: pseudo-observations fed back).  A fix is reported, not fed back: the reported
solution is the running Gaussian conditioned on the accepted integers
(:meth:`DifferentialFusion.fixed_solution`, applied like the range's sphere whenever the
navigator reports); GLONASS's double differences (two wavelengths) stay float.

Epochs: the UAV's epoch is held (:meth:`DifferentialFusion.holds`) while the UGV's raw GNSS
is arriving, with the instant's ranges, until the instant is complete
(:meth:`DifferentialFusion.close`: the driver's epoch end, or the first event of a later
instant); without the UGV's epoch, or its report, or two common satellites, the instant
goes to the single-receiver filter as it came ("single").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from coopnav_mav.core.ekf import joseph_update, scalar_update
from coopnav_mav.core.enums import FIX_STATES
from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.models import pseudorange, uwb_range
from coopnav_mav.core.models.pseudorange import GnssGeometry
from coopnav_mav.core.nav.anchor import ANCHOR_MATCH_M, AnchorTerms
from coopnav_mav.core.nav.uwb import FREE, MIN_CURV_VAR_M2, MIN_SATS_COUPLED, MOMENTS, CurvTrack
from coopnav_mav.core.process import POS
from coopnav_mav.core.rtk import dd, dd_carrier, dd_pseudorange, slips
from coopnav_mav.core.rtk.ambiguity import (
    AmbiguityResolver,
    ArConfig,
    RangeConstraint,
    by_elevation,
    condition,
    dd_map,
)
from coopnav_mav.core.rtk.baseline import RtkConfig
from coopnav_mav.core.rtk.observables import RtkEpoch, from_gnss
from coopnav_mav.core.sensor_specs import multipath_scale
from coopnav_mav.core.types import GnssEpoch, StandaloneFix, UwbRange, VehicleState

SINGLE, FLOAT, FIXED = FIX_STATES
SAME_EPOCH_S = 1e-3
"""The UGV's epoch is the UAV's when their times agree to this (both receivers measure at
the top of the GPS second)."""
SAME_INSTANT_S = 0.5
"""A range (or the UGV's report) belongs to the held instant within this."""
UGV_RECENT_S = 5.0
"""The UAV's epochs are held for the UGV's while its raw GNSS came this recently."""
MAX_GAP_S = 5.0
"""Single-difference states older than this (no differential epoch since) restart."""
MIN_COMMON_SATS = 2
"""One double difference at least (the INS and the range carry the rest)."""
DEFAULT_ANCHOR_ID = 2
"""The UGV's radio (system id 2), for the report of an instant without a range."""
AMB_RW_CYCLES2_PER_S = RtkConfig().amb_rw_cycles_per_sqrt_s ** 2
"""The single-difference ambiguities' random walk (RTKLIB's ``prnbias``)."""
W_KEYS = tuple(("differential", f"w{i}") for i in range(3))
"""The UGV report's white error, a state for one epoch (module docstring)."""
UGV_MP = "ugv_mp"
SD_PMP = "sdpmp"
COUNTERS = (
    "dd_epochs", "dd_code_used", "dd_phase_used", "dd_phase_rejected", "dd_amb_new",
    "dd_amb_reset", "slip_lli", "slip_gf", "slip_doppler", "ar_fixed", "ar_float",
    "ar_refused", "ar_coarse", "ar_hold", "dd_range_linear", "dd_range_retie",
    "dd_range_inconsistent",
)  # fmt: skip
"""The differential fusion's counters (in the hypothesis' ``fs.counters``)."""
POS_COLS = np.arange(POS.start, POS.stop)
RETIE_FACTOR = 4.0
"""A tied track's identity is imposed again when the curvature's variance has fallen by
this factor since its tie (:meth:`DifferentialFusion._impose_identity`)."""


@dataclass(frozen=True, slots=True, eq=False)
class DifferentialStatus:
    """The relative solution of the last epoch (``fix_state`` one of
    :data:`~coopnav_mav.core.enums.FIX_STATES`; NaN baseline when ``single``)."""

    t_gps_s: float
    fix_state: str
    ratio: float  # the ratio test's statistic (NaN when no search ran)
    n_fixed: int  # double-difference ambiguities fixed
    n_sats: int  # satellites in the double differences
    baseline_ecef_m: np.ndarray  # (3,) UAV minus UGV, both true positions estimated
    baseline_cov_ecef_m2: np.ndarray  # (3, 3)

    @classmethod
    def single(cls, t_gps_s: float) -> DifferentialStatus:
        return cls(t_gps_s, SINGLE, math.nan, 0, 0, np.full(3, np.nan), np.full((3, 3), np.nan))


@dataclass(slots=True, eq=False)
class _Instant:
    """The UAV's epoch held for its instant's end, with the instant's ranges."""

    t_gps_s: float
    uav: GnssEpoch
    ranges: list[UwbRange] = field(default_factory=list)


@dataclass(slots=True, eq=False)
class _Track(CurvTrack):
    """A range track of the double differences (module docstring), kept among the range
    fusion's own (``UwbFusion.tracks``, which report the free ones' spheres): ``mode`` is
    ``free`` until the track's identity is in the filter, then ``moments``; the report's
    white part is a state here, so ``W`` is zero.  ``v2_tie_m2``: the moments' variance the
    identity was last imposed with."""

    v2_tie_m2: float = math.inf


def _curv_key(anchor_id: int) -> tuple:
    return (("anchor", anchor_id), "curv")  # the range fusion's key: one track an anchor


@dataclass(slots=True, eq=False)
class _FixGate:
    """What a fix must pass besides the ratio test (:data:`~coopnav_mav.core.rtk.ambiguity.
    Check`): a fixed baseline whose own 3-D sigma exceeds ``max_sigma_m`` is no fixed
    solution (too few satellites, or too poor a geometry, for the integers to give
    centimetres: ``coarse``), and the range's constraint when there is one."""

    max_sigma_m: float
    range_check: RangeConstraint | None
    coarse: bool = False

    def __call__(self, b: np.ndarray, P_b: np.ndarray) -> bool:
        self.coarse = not float(np.trace(P_b)) <= self.max_sigma_m**2
        if self.coarse:
            return False
        return self.range_check is None or self.range_check(b, P_b)


@dataclass(frozen=True, slots=True, eq=False)
class _Fix:
    """The accepted integers, by state key: ``N[other] - N[ref] = integers``."""

    other: tuple
    ref: tuple
    integers: np.ndarray


def _is_own(key) -> bool:
    """The differential fusion's states: per signal (:func:`_is_signal_state`) and its
    own (the report's white part, the range tracks' curvature)."""
    return _is_signal_state(key) or (isinstance(key, tuple) and key[:1] == ("differential",))


def _is_signal_state(key) -> bool:
    return (
        isinstance(key, tuple)
        and len(key) == 2
        and isinstance(key[1], str)
        and (key[1] == UGV_MP or key[1].startswith((dd_carrier.AMB_KIND + "_", SD_PMP + "_")))
    )


def _take(g: GnssGeometry, k: np.ndarray) -> GnssGeometry:
    """The geometry of the satellites ``k`` (rows) only."""
    per_sat = ("range_m", "u_ecef", "u_enu", "az_rad", "el_rad", "tropo_map", "tropo_model_m")
    return replace(g, **{f: getattr(g, f)[k] for f in per_sat})


def _blank_phase(e: GnssEpoch) -> GnssEpoch:
    """The epoch without its carrier: what the UAV's own (code) rows take."""
    nan = np.full(e.n, np.nan)
    return GnssEpoch(
        e.t_gps_s, e.vehicle, e.epoch_seq, e.sat_ids, e.pseudorange_m, nan, e.doppler_hz,
        e.cn0_dbhz, e.wavelength_m, e.lock, e.slip, e.sat_pos_ecef_m, e.sat_vel_ecef_mps,
        e.sat_clock_m,
    )  # fmt: skip


class DifferentialFusion:
    """The double differences, the range on the relative vector and the integer ambiguities
    of one hypothesis (module docstring)."""

    def __init__(self, fs, gnss, uwb) -> None:
        self.fs, self.gnss, self.uwb = fs, gnss, uwb
        c = fs.cfg
        self.resolver = AmbiguityResolver(
            ArConfig(ratio_threshold=c.ar_ratio, min_success_rate=c.ar_min_success_rate,
                     hold=c.ar_hold)
        )  # fmt: skip
        self.detectors = {v: slips.SlipDetector() for v in ("uav", "ugv")}
        self.status = DifferentialStatus.single(math.nan)
        self.active = False  # the last instant was differential
        self.fix: _Fix | None = None
        self._held: _Instant | None = None
        self._ugv_epoch: GnssEpoch | None = None
        self._ugv_fix: StandaloneFix | None = None
        self._ugv_state: VehicleState | None = None
        self._anchor_id = DEFAULT_ANCHOR_ID
        self._t_dd: float | None = None
        for k in COUNTERS:
            fs.counters.setdefault(k, 0)

    # ------------------------------------------------------------------------- inputs
    def on_ugv_epoch(self, e: GnssEpoch) -> None:
        self._ugv_epoch = e

    def on_ugv_fix(self, fix: StandaloneFix) -> None:
        self._ugv_fix = fix

    def on_ugv_state(self, s: VehicleState) -> None:
        self._ugv_state = s

    def reset(self) -> None:
        """Forget the relative solution (a mirror hypothesis: its ambiguities were fitted
        to the other point)."""
        es = self.fs.es
        es.remove([k for k in es.keys if _is_own(k)])
        self._drop_tracks()
        for d in self.detectors.values():
            d.reset()
        self.resolver.reset()
        self.fix = None
        self.active = False
        self._t_dd = None

    def holds(self, ev) -> bool:
        """Hold the UAV's epoch (while the UGV's raw GNSS is arriving) and the ranges of a
        held instant for :meth:`close`; False: the event takes the single-receiver path."""
        if isinstance(ev, GnssEpoch):
            u = self._ugv_epoch
            if u is None or ev.t_gps_s - u.t_gps_s > UGV_RECENT_S:
                return False
            self._held = _Instant(ev.t_gps_s, ev)
            return True
        h = self._held
        if (
            isinstance(ev, UwbRange)
            and h is not None
            and abs(ev.t_gps_s - h.t_gps_s) < SAME_INSTANT_S
        ):
            h.ranges.append(ev)
            return True
        return False

    def holding(self, ev) -> bool:
        """``ev`` is held for the instant's end."""
        h = self._held
        return h is not None and (ev is h.uav or any(ev is u for u in h.ranges))

    def held_ranges(self) -> list[UwbRange]:
        return list(self._held.ranges) if self._held is not None else []

    def due(self, t_gps_s: float) -> bool:
        """An instant at or before ``t_gps_s`` is held (:meth:`close` fuses it)."""
        return self._held is not None and self._held.t_gps_s <= t_gps_s

    def close(self, t_gps_s: float) -> list:
        """Fuse the held instant if it is at or before ``t_gps_s``: as double differences
        when the UGV's epoch and report of the instant are in; else the events to fuse on
        the single-receiver path, in their order."""
        inst = self._held
        if not self.due(t_gps_s):
            return []
        self._held = None
        rep = self._report(inst)
        ugv = self._ugv_epoch
        if rep is not None and ugv is not None and abs(ugv.t_gps_s - inst.t_gps_s) < SAME_EPOCH_S:
            rover = from_gnss(inst.uav)
            base = from_gnss(ugv, self._ugv_fix)
            ids, ir, ib = self._common(rover, base)
            if len(ids) >= MIN_COMMON_SATS:
                return self._differential(inst, rover, base, ids, ir, ib, rep)
        self._leave(inst.t_gps_s)
        return [inst.uav, *inst.ranges]

    # ---------------------------------------------------------------------- the instant
    def _report(self, inst: _Instant) -> UwbRange | None:
        """The UGV's report of the instant, as the anchor model reads it: the first range's
        anchor, else the UGV's state with its fix's accuracy (a range without a value)."""
        for u in inst.ranges:
            if np.all(np.isfinite(u.anchor_pos_ecef_m)):
                self._anchor_id = u.anchor_id
                return u
        s = self._ugv_state
        if s is None or abs(s.t_gps_s - inst.t_gps_s) > SAME_INSTANT_S:
            return None
        if not np.all(np.isfinite(s.pos_ecef_m)):
            return None
        fix = self._ugv_fix
        fresh = fix is not None and abs(fix.t_gps_s - inst.t_gps_s) < SAME_INSTANT_S
        hacc, vacc = (fix.hacc_m, fix.vacc_m) if fresh else (math.nan, math.nan)
        return UwbRange(inst.t_gps_s, math.nan, math.nan, np.asarray(s.pos_ecef_m, float),
                        hacc, vacc, self._anchor_id)  # fmt: skip

    @staticmethod
    def _common(rover: RtkEpoch, base: RtkEpoch):
        ids, ir, ib = dd.common_satellites(rover.sat_ids, base.sat_ids)
        ok = (
            np.isfinite(rover.code_m[ir, 0]) & np.isfinite(base.code_m[ib, 0])
            & np.all(np.isfinite(rover.sat_pos_ecef_m[ir]), axis=1)
            & np.all(np.isfinite(base.sat_pos_ecef_m[ib]), axis=1)
            & np.isfinite(rover.sat_clock_m[ir]) & np.isfinite(base.sat_clock_m[ib])
        )  # fmt: skip
        k = np.flatnonzero(ok)
        return tuple(ids[i] for i in k), ir[k], ib[k]

    def _leave(self, t_gps_s: float) -> None:
        """A single epoch: no relative solution; the single-difference states wait (for
        :data:`MAX_GAP_S`) for the next differential epoch."""
        self.active = False
        self.fix = None
        self.resolver.reset()
        self.status = DifferentialStatus.single(t_gps_s)
        self.fs.es.remove(list(W_KEYS))
        self._drop_tracks()

    def _enter(self) -> None:
        """From the single-receiver filter to double differences: its phases end (the
        carrier is the double differences' now)."""
        self.gnss.restart_phases()
        self.active = True

    @property
    def tracks(self) -> dict[int, _Track]:
        """The double differences' range tracks, by anchor."""
        return {a: tr for a, tr in self.uwb.tracks.items() if isinstance(tr, _Track)}

    def _end_tracks(self) -> None:
        """The range fusion's own curvature tracks end when a range is fused here (module
        docstring): their spheres would count a range twice."""
        self._drop_tracks(lambda tr: not isinstance(tr, _Track))

    def _drop_tracks(self, which=lambda tr: isinstance(tr, _Track)) -> None:
        """Forget the tracks ``which`` selects (the double differences' by default) and
        their curvature states."""
        uwb = self.uwb
        gone = [a for a, tr in uwb.tracks.items() if which(tr)]
        self.fs.es.remove([_curv_key(a) for a in gone])
        for a in gone:
            del uwb.tracks[a]

    def _differential(self, inst, rover, base, ids, ir, ib, rep) -> list:
        fs = self.fs
        c, cnt = fs.cfg, fs.counters
        t = inst.t_gps_s
        fs.propagate_to(t)
        if self._t_dd is not None and t - self._t_dd > MAX_GAP_S:
            self.reset()
        dt = 0.0 if self._t_dd is None else t - self._t_dd
        if not self.active:
            self._enter()
        self.gnss.update(_blank_phase(inst.uav))
        a = np.asarray(rep.anchor_pos_ecef_m, dtype=float)
        mine = [u for u in inst.ranges
                if u.anchor_id == rep.anchor_id
                and float(np.linalg.norm(np.asarray(u.anchor_pos_ecef_m) - a)) <= ANCHOR_MATCH_M]  # fmt: skip
        others = [u for u in inst.ranges if u not in mine]
        slip_r = self._slips("uav", rover, ir, dt)
        slip_b = self._slips("ugv", base, ib, dt)
        self._t_dd = t
        cnt["dd_epochs"] += 1
        # the signals above the mask (the UAV's elevations: the UGV's differ by hundredths
        # of a degree at these baselines)
        r = fs.motion.pos_at(t)
        g_r = pseudorange.geometry(rover.sat_pos_ecef_m[ir], r, c.rel_humidity)
        k = np.flatnonzero(g_r.el_rad >= c.el_mask_rad)
        if k.size < ir.size:
            g_r = _take(g_r, k)
        ids = tuple(ids[i] for i in k)
        ir, ib, slip_r, slip_b = ir[k], ib[k], slip_r[k], slip_b[k]
        el_r = g_r.el_rad
        nf = min(len(rover.freqs), len(base.freqs))
        freqs = rover.freqs[:nf]
        code_sd = dd.single_difference(rover.code_m[ir, :nf], base.code_m[ib, :nf])
        phase_sd = dd.single_difference(rover.phase_cycles[ir, :nf], base.phase_cycles[ib, :nf])
        lam = rover.wavelength_m[ir, :nf]
        same_lam = np.abs(lam - base.wavelength_m[ib, :nf]) < 1e-9
        code_ok = np.isfinite(code_sd[:, 0])
        phase_ok = np.isfinite(phase_sd) & same_lam & code_ok[:, None] & c.use_carrier
        lay_c = dd.layout(ids, freqs[:1], code_ok[:, None], el_r)
        lay_p = dd.layout(ids, freqs, phase_ok, el_r)
        self._sync_states(lay_c, lay_p, code_sd, phase_sd, lam, slip_r | slip_b)
        if mine:
            # before any column is taken: removing their states moves the columns after
            self._end_tracks()
        # the report's error states and the radios' offset (after the sync: the anchor
        # model may grow the state; only appending follows, so its columns hold)
        terms = self.uwb.anchors.terms(rep, a)
        for u in mine:
            self.uwb._bias_state(u.anchor_id)  # the range fusion's own state, shared
        es = fs.es
        cols, M = self._with_white(terms)
        base_pos = dd_pseudorange.true_base(a, es.x, cols, M)
        g_b = pseudorange.geometry(base.sat_pos_ecef_m[ib], base_pos, c.rel_humidity)
        pg = dd_pseudorange.PairGeometry(g_r, g_b)  # what dd_pseudorange.geometry gives
        clk_r, clk_b = rover.sat_clock_m[ir], base.sat_clock_m[ib]
        self._update(lay_c, lay_p, pg, clk_r, clk_b, code_sd, phase_sd, lam, cols, M)
        check = None
        for u in mine:
            check = self._fuse_range(u, cols, M, terms.W) or check
        self._resolve(t, lay_p, pg, cols, M, a, check if c.ar_range_check else None, len(ids))
        return others

    def _slips(self, vehicle: str, ep: RtkEpoch, rows: np.ndarray, dt: float) -> np.ndarray:
        """One receiver's slips (its detector's), counted in the hypothesis' counters."""
        det = self.detectors[vehicle]
        before = dict(det.counters)
        out = det.step(ep, rows, dt)
        for k, v in det.counters.items():
            self.fs.counters[k] += v - before.get(k, 0)
        return out

    # -------------------------------------------------------------------------- states
    def _sync_states(self, lay_c, lay_p, code_sd, phase_sd, lam, slipped) -> None:
        """The epoch's own states: new ones for new signals, restarted ambiguities for
        slips, none for signals gone (module docstring)."""
        fs = self.fs
        c, es, cnt = fs.cfg, fs.es, fs.counters
        amb = dd_carrier.amb_keys(lay_p)
        pmp = lay_p.signal_keys(SD_PMP)
        ugv = [(lay_c.sat_ids[i], UGV_MP) for i in lay_c.sat]
        keep = set(amb) | set(pmp) | set(ugv)
        es.remove([k for k in es.keys if _is_signal_state(k) and k not in keep])
        lam_s = lay_p.gather(lam)
        x0 = lay_p.gather(phase_sd) - lay_p.gather(code_sd) / lam_s  # clock-free: RTKLIB's
        bad = ~np.isfinite(x0)  # the band has no code: the first band's
        x0[bad] = (lay_p.gather(phase_sd) - code_sd[lay_p.sat, 0] / lam_s)[bad]
        var0 = (c.amb_init_sigma_m / lam_s) ** 2
        idx = es.indices(amb)
        slip = lay_p.gather(slipped) & (idx >= 0)
        for j in np.flatnonzero(slip):
            es.reset(amb[j], float(x0[j]), float(var0[j]))
        cnt["dd_amb_reset"] += int(np.count_nonzero(slip))
        new = idx < 0
        if np.any(new):
            keys = [amb[j] for j in np.flatnonzero(new)]
            es.add(keys, x0[new], var0[new], math.inf, 0.0, AMB_RW_CYCLES2_PER_S)
            cnt["dd_amb_new"] += len(keys)
        sig_p = math.hypot(c.gnss.mp_phase_sigma_m, c.ugv_gnss.mp_phase_sigma_m)
        tau_p = max(c.gnss.mp_tau_s, c.ugv_gnss.mp_tau_s)
        self._add_gm([k for k in pmp if k not in es], sig_p, tau_p)
        self._add_gm([k for k in ugv if k not in es], c.ugv_gnss.mp_sigma_m, c.ugv_gnss.mp_tau_s)

    def _add_gm(self, keys: list, sigma: float, tau_s: float) -> None:
        if keys and sigma > 0.0:
            n = len(keys)
            self.fs.es.add(keys, np.zeros(n), np.full(n, sigma * sigma), tau_s, sigma)

    def _with_white(self, terms) -> tuple[np.ndarray, np.ndarray]:
        """The anchor's columns and map with the report's white part as this epoch's
        states ``w`` (module docstring): ``(cols, M)`` of ``a - M x``."""
        es = self.fs.es
        es.remove(list(W_KEYS))  # the last epoch's
        W = np.asarray(terms.W, dtype=float)
        if not np.any(W):
            return terms.cols, terms.M
        iw = es.add(list(W_KEYS), np.zeros(3), np.ones(3), math.inf, np.zeros(3))
        es.P[np.ix_(iw, iw)] = 0.5 * (W + W.T)
        return np.concatenate((terms.cols, iw)).astype(np.int64), np.hstack((terms.M, np.eye(3)))

    # -------------------------------------------------------------------------- update
    def _bias_terms(self, lay_c, lay_p, pg, lam):
        """The per-signal states of the code and phase double differences
        (:data:`~coopnav_mav.core.rtk.dd.BiasTerm`): the UAV's code multipath (its own
        filter's), the UGV's, and the single-differenced phase multipath, each times its
        elevation factor (the phase's per band, in that band's metres)."""
        c = self.fs.cfg
        k_r = multipath_scale(c.gnss.mp_el_model, pg.rover.el_rad)
        k_b = multipath_scale(c.ugv_gnss.mp_el_model, pg.base.el_rad)
        sats_c = [lay_c.sat_ids[i] for i in lay_c.sat]
        code = [([(s, "mp") for s in sats_c], k_r[lay_c.sat]),
                ([(s, UGV_MP) for s in sats_c], -k_b[lay_c.sat])]  # fmt: skip
        band = lay_p.gather(lam) / lam[lay_p.sat, 0]
        phase = [(lay_p.signal_keys(SD_PMP), k_r[lay_p.sat] * band)]
        return code, phase

    def _update(self, lay_c, lay_p, pg, clk_r, clk_b, code_sd, phase_sd, lam, cols, M) -> None:
        """The code and phase double differences in one gated update (module docstring)."""
        fs = self.fs
        c, es, cnt = fs.cfg, fs.es, fs.counters
        terms_c, terms_p = self._bias_terms(lay_c, lay_p, pg, lam)
        lam_s = lay_p.gather(lam)
        amb = np.append(es.x, 0.0)[es.indices(dd_carrier.amb_keys(lay_p))]
        y_c = lay_c.D @ lay_c.gather(code_sd) - dd_pseudorange.predict(
            pg, lay_c, clk_r, clk_b, dd.signal_bias(lay_c, es, es.x, terms_c)
        )
        y_p = lay_p.D @ (lay_p.gather(phase_sd) * lam_s) - dd_carrier.predict(
            pg, lay_p, clk_r, clk_b, lam_s, amb, dd.signal_bias(lay_p, es, es.x, terms_p))  # fmt: skip
        H_c, cc = dd_pseudorange.rows(pg, lay_c, es, POS_COLS, cols, M, terms_c)
        H_p, cp = dd_carrier.rows(pg, lay_p, es, lam_s, POS_COLS, cols, M, terms_p)
        R_c = dd.covariance(lay_c.D, self._code_var(lay_c, pg))
        R_p = dd.covariance(lay_p.D, self._phase_var(lay_p, pg, lam))
        m_c = y_c.size
        y = np.concatenate((y_c, y_p))
        if y.size == 0:
            return
        H = np.vstack((H_c, H_p))
        R = np.zeros((y.size, y.size))
        R[:m_c, :m_c] = R_c
        R[m_c:, m_c:] = R_p
        cols_all = np.unique(np.concatenate((cc, cp)))
        Hs = H[:, cols_all]
        S = Hs @ es.P[np.ix_(cols_all, cols_all)] @ Hs.T + R
        gate = np.concatenate(
            (np.full(m_c, c.gate_code_chi2), np.full(y_p.size, c.gate_phase_chi2))
        )
        ok = y * y <= np.diag(S) * gate  # NaN: refused
        fs.score(y_c[ok[:m_c]], S[np.ix_(np.flatnonzero(ok[:m_c]), np.flatnonzero(ok[:m_c]))])
        bad_p = np.flatnonzero(~ok[m_c:])
        if bad_p.size:
            # a reset state's rows wait for the next epoch (their innovations are the old
            # state's)
            ok[m_c:] &= ~self._reset_gated(lay_p, bad_p, code_sd, phase_sd, lam)
        cnt["dd_code_used"] += int(np.count_nonzero(ok[:m_c]))
        cnt["dd_phase_used"] += int(np.count_nonzero(ok[m_c:]))
        cnt["dd_phase_rejected"] += int(bad_p.size)
        if not np.any(ok):
            return
        Hw, yw = dd.whiten(H[ok], y[ok], R[np.ix_(ok, ok)])
        res = joseph_update(es.P, Hw, yw, np.ones(yw.size), gate=math.inf, cols=cols_all)
        es.P = res.P
        fs.feedback(res.dx)

    def _code_var(self, lay_c, pg) -> np.ndarray:
        """Per code signal, the single difference's white variance: both receivers' noise,
        and the UAV's multipath where its filter carries no state of it."""
        c, es = self.fs.cfg, self.fs.es
        v = (c.gnss.code_sigma_m * c.code_sigma_scale) ** 2 + c.ugv_gnss.code_sigma_m**2
        var = np.full(lay_c.n_signals, v)
        sats = [lay_c.sat_ids[i] for i in lay_c.sat]
        no_mp = es.indices((s, "mp") for s in sats) < 0
        k_r = multipath_scale(c.gnss.mp_el_model, pg.rover.el_rad)[lay_c.sat]
        var[no_mp] += (c.gnss.mp_sigma_m * k_r[no_mp]) ** 2
        return var

    def _phase_var(self, lay_p, pg, lam) -> np.ndarray:
        """Per phase signal, the single difference's white variance (m^2): each receiver's
        ``phase_sigma / sin(el)`` at its own elevation, the same in cycles on every band."""
        c = self.fs.cfg
        v = c.gnss.phase_noise_sigma_m(pg.rover.el_rad) ** 2
        v = v + c.ugv_gnss.phase_noise_sigma_m(pg.base.el_rad) ** 2
        band = lay_p.gather(lam) / lam[lay_p.sat, 0]
        return v[lay_p.sat] * band * band

    def _reset_gated(self, lay_p, bad_rows, code_sd, phase_sd, lam) -> np.ndarray:
        """Gated phase rows are slips until shown otherwise: the non-reference signal of
        each, or the reference when most of its group's rows failed, restarts.  Per phase
        row: one of its signals restarted."""
        fs = self.fs
        es, cnt = fs.es, fs.counters
        keys = dd_carrier.amb_keys(lay_p)
        fails = np.bincount(lay_p.ref[bad_rows], minlength=lay_p.n_signals)
        rows_of = np.bincount(lay_p.ref, minlength=lay_p.n_signals)
        ref_bad = (fails >= 2) & (2 * fails >= rows_of)
        sig = {int(s) for s in np.flatnonzero(ref_bad)}
        sig |= {int(lay_p.other[r]) for r in bad_rows if not ref_bad[lay_p.ref[r]]}
        lam_s = lay_p.gather(lam)
        x0 = lay_p.gather(phase_sd) - code_sd[lay_p.sat, 0] / lam_s
        var0 = (fs.cfg.amb_init_sigma_m / lam_s) ** 2
        hit = np.zeros(lay_p.n_signals, dtype=bool)
        for s in sorted(sig):
            if keys[s] in es:
                es.reset(keys[s], float(x0[s]), float(var0[s]))
                cnt["dd_amb_reset"] += 1
                hit[s] = True
        return hit[lay_p.other] | hit[lay_p.ref]

    def _relative(self, cols, M) -> np.ndarray:
        """``B (3, n)``: the relative vector's error ``dd = B dx`` (the UAV's position less
        the base's, whose true position is ``a - M x``) on the present state."""
        B = np.zeros((3, self.fs.es.n))
        B[:, POS] = np.eye(3)
        B[:, cols] += M
        return B

    def _fuse_range(self, u: UwbRange, cols, M, W) -> RangeConstraint | None:
        """The range on the relative vector through its track's curvature state (module
        docstring; ``W`` the report's white part, a state of the epoch here); the constraint
        it puts on a fix."""
        fs = self.fs
        c, es, cnt, w = fs.cfg, fs.es, fs.counters, self.uwb
        if not (math.isfinite(u.range_m) and u.range_m >= 0.0):
            cnt["uwb_refused"] += 1
            return None
        t = u.t_gps_s
        r = fs.motion.pos_at(t)
        a = np.asarray(u.anchor_pos_ecef_m, dtype=float)
        d_hat = uwb_range.relative_ecef(r, a, M, es.x[cols])
        rho = float(np.linalg.norm(d_hat))
        if rho < uwb_range.MIN_RANGE_M:
            cnt["uwb_refused"] += 1
            return None
        u_new = d_hat / rho
        key = _curv_key(u.anchor_id)
        tr = self.uwb.tracks.get(u.anchor_id)
        if not isinstance(tr, _Track) or t - tr.t_gps_s > MAX_GAP_S or key not in es:
            tr = None
        B = self._relative(cols, M)
        P_rel = B @ es.P @ B.T
        p_nlos = uwb_range.nlos_probability(c.uwb, u.rx_power_dbm, u.fp_power_dbm)
        rvar = uwb_range.noise(c.uwb, u.range_sigma_m)  # the report's white part: a state here
        free_start = tr is None
        if free_start:
            # as the range fusion's tracks: free from its first range, which is spent on
            # the curvature (:meth:`.uwb.UwbFusion._diffuse_curv`, below)
            tr = _Track(u_new, r, fs.pos_corr_total_m.copy(), a.copy(), t, FREE)
        else:
            # the relative motion the filter propagated since the last range (not its
            # corrections), carried exactly to the new line of sight (:mod:`.uwb`'s carry;
            # a free track couples the motion's cross-range term under the range fusion's
            # own condition)
            dd = (r - tr.r_mark) - (fs.pos_corr_total_m - tr.corr_mark) - (a - tr.a_mark)
            couple = True
            if tr.mode == FREE:
                _, v_perp = uwb_range.split_variance(u_new, P_rel)
                couple = (len(self.gnss.sats) >= MIN_SATS_COUPLED
                          and v_perp < (c.uwb_couple_fraction * rho) ** 2)  # fmt: skip
            S_dd = w.displacement_cov(u, W, t - tr.t_gps_s, report=False)
            w._carry(key, tr.u, u_new, d_hat, dd, AnchorTerms(cols, M, None, "dd"), couple,
                     P_rel, S_dd)  # fmt: skip
            i_c = es.index(key)
            if tr.mode != FREE:
                # once in the filter, the curvature wanders like the range fusion's tied
                # tracks: a random walk of the present curvature's variance
                _, v2 = uwb_range.curvature(u_new, rho, P_rel)
                es.P[i_c, i_c] += 2.0 * v2 * (t - tr.t_gps_s) / c.uwb_curv_tau_s
        w.last_range_m = float(u.range_m)
        i_b = w._bias_state(u.anchor_id)
        h_rest = uwb_range.rows(u_new, es.n, cols, M, None, i_b)
        pred_rest = uwb_range.predict_state(r, a, es.x, cols, M, None, i_b, 0.0)
        if free_start:
            beta, beta_var = uwb_range.bias(c.uwb, p_nlos)
            w._diffuse_curv(key, u, u.range_m - pred_rest - beta, h_rest, rvar + beta_var)
            w.p_nlos = p_nlos
        else:
            # the range fusion's own scalar update (its blocked-path mixture, gate, score,
            # counters, diagnostics)
            i_c = es.index(key)
            h = h_rest.copy()
            h[i_c] = 1.0
            p_nlos = w._fuse_mixture(u, h, pred_rest + float(es.x[i_c]), rvar, p_nlos)
        beta, beta_var = uwb_range.bias(c.uwb, p_nlos)
        noise = rvar + beta_var
        self._impose_identity(tr, key, u_new, t, a, cols, M, noise)
        tr.u = u_new
        tr.r_mark = fs.motion.pos_at(t)
        tr.corr_mark = fs.pos_corr_total_m.copy()
        tr.a_mark = a.copy()
        tr.t_gps_s = t
        nc = es.n_core
        tr.col_keys = tuple(int(i) if i < nc else es.keys[i - nc] for i in cols)
        tr.M = np.asarray(M, dtype=float).copy()
        tr.W = np.zeros((3, 3))
        tr.up = R_enu2ecef(*(float(v) for v in ecef2lla(a)[:2]))[:, 2]
        self.uwb.tracks[u.anchor_id] = tr
        off = 0.0 if i_b is None else float(es.x[i_b])
        var_b = 0.0 if i_b is None else float(es.P[i_b, i_b])
        return RangeConstraint(float(u.range_m) - beta - off, noise + var_b)

    def _impose_identity(self, tr, key, u_ref, t, a, cols, M, noise_m2: float) -> None:
        """Once the relative vector is known well enough that the curvature is as small
        as the radio's noise (its moments' variance below it), the track's identity
        ``c = |d| - u . d`` goes into the running filter, linearised at the estimate
        with its second-order moments (Gelb): ``x_c + dc = c_u(d) + grad . dd + b2 + v``,
        ``v`` of variance ``v2``, gated.  From then on the range's along-range information
        is the filter's, which the ambiguities need; before, the identity is applied when a
        solution is reported (the sphere of a free track, :meth:`.uwb.UwbFusion.sphere_terms`).

        Tied, the curvature state keeps the variance it was tied with (the ranges see
        ``u . d + c`` only) while the double differences go on shrinking the relative
        vector's spread, and with it the curvature's: the identity is imposed again when
        the present ``v2`` has fallen to ``1 / RETIE_FACTOR`` of the first tie's, if that tie
        was above ``1 / RETIE_FACTOR`` of the radio's noise, so the range's along-range
        information follows the geometry instead of staying at the first tie's.  Two ties a
        track at most; the second's linearisation error is counted as new, at most a
        quarter more information than it holds.  (Tying earlier, at ten times the radio's
        sigma, was measured and left: where the filter's multipath model is half the
        truth, the first epoch's tie takes a cross-range error of tens of metres for a few
        and holds the along-range metres off: ``docs/filter.md``.)"""
        fs = self.fs
        es = fs.es
        d = uwb_range.relative_ecef(fs.motion.pos_at(t), a, M, es.x[cols])
        rho = float(np.linalg.norm(d))
        B = self._relative(cols, M)
        b2, v2 = uwb_range.curvature(d / rho, rho, B @ es.P @ B.T)
        if tr.mode == FREE:
            limit = noise_m2
        elif tr.v2_tie_m2 > noise_m2 / RETIE_FACTOR:
            limit = tr.v2_tie_m2 / RETIE_FACTOR
        else:
            return  # tied within the radio's noise: a new tie would add next to nothing
        if v2 > limit:
            return
        i_c = es.index(key)
        grad = d / rho - u_ref
        h = -(grad @ B)
        h[i_c] += 1.0
        y = rho - float(u_ref @ d) + b2 - float(es.x[i_c])
        # gated as the range is: through the curvature the range's along-range value meets
        # the double differences' here, and a range they disagree with stays out of the
        # running filter (the track stays as it was; the fix check still sees it)
        v2 = max(v2, MIN_CURV_VAR_M2)
        res = scalar_update(es.P, h, y, v2, fs.cfg.gate_uwb_chi2)
        if not res.accepted[0]:
            fs.counters["dd_range_inconsistent"] += 1
            return
        es.P = res.P
        fs.feedback(res.dx)
        fs.counters["dd_range_linear" if tr.mode == FREE else "dd_range_retie"] += 1
        tr.mode = MOMENTS
        tr.v2_tie_m2 = v2

    # --------------------------------------------------------------------- ambiguities
    def _resolve(self, t, lay_p, pg, cols, M, a, check, n_sats: int) -> None:
        """Integer resolution of the epoch's double differences (module docstring)."""
        fs = self.fs
        es, cnt = fs.es, fs.counters
        B = self._relative(cols, M)
        T, rows = dd_map(lay_p, es)
        glonass = np.char.startswith(np.asarray(lay_p.sat_ids, dtype=str)[lay_p.sat], "R")
        keep = ~(glonass[lay_p.other[rows]] | glonass[lay_p.ref[rows]])
        T, rows = T[keep], rows[keep]
        priority, labels = by_elevation(lay_p, rows, pg.rover.el_rad)
        b0 = fs.motion.pos_at(t) - a
        gate = _FixGate(fs.cfg.ar_fixed_sigma_m, check)
        out = self.resolver.step(es.x, es.P, T, priority, labels, B, b0, gate)
        cnt[f"ar_{out.status}"] += 1
        if gate.coarse:
            cnt["ar_coarse"] += 1
        keys = dd_carrier.amb_keys(lay_p)
        if out.status == FIXED:
            sel = np.flatnonzero(out.resolution.fixed)
            self.fix = _Fix(
                tuple(keys[lay_p.other[rows[i]]] for i in sel),
                tuple(keys[lay_p.ref[rows[i]]] for i in sel),
                out.resolution.a_fixed[sel].copy(),
            )
            x, P = out.x_fixed, out.P_fixed
        else:
            self.fix = None
            x, P = es.x, es.P
        self.status = DifferentialStatus(
            t, FIXED if out.status == FIXED else FLOAT, out.resolution.ratio, out.n_fixed,
            n_sats, b0 + B @ x, B @ P @ B.T,
        )  # fmt: skip
        if out.hold is not None:
            H, y, r = out.hold
            res = joseph_update(es.P, H, y, r, gate=math.inf)
            es.P = res.P
            fs.feedback(res.dx)
            cnt["ar_hold"] += 1

    def fixed_solution(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(dx, P_fix)``: the correction and covariance that condition the running
        Gaussian (covariance ``P``, nominal ``es.x``) on the accepted integers; no
        correction without a fix (module docstring).  Never fed back."""
        es = self.fs.es
        fix = self.fix
        if fix is None:
            return np.zeros(es.n), P
        i_o, i_r = es.indices(fix.other), es.indices(fix.ref)
        if np.any(i_o < 0) or np.any(i_r < 0):
            return np.zeros(es.n), P
        T = np.zeros((fix.integers.size, es.n))
        k = np.arange(fix.integers.size)
        T[k, i_o] = 1.0
        T[k, i_r] = -1.0
        x_fix, P_fix = condition(es.x, P, T, fix.integers)
        return x_fix - es.x, P_fix
