"""The UAV's navigation filter: tightly coupled GNSS/INS with UWB ranges (paper sec. 3.1-3.2).

Error-state EKF with closed-loop feedback (every update corrects the INS and the error state
returns to zero).  State: the 18 core errors of :mod:`~coopnav_mav.core.process` (attitude,
velocity, position, accelerometer and gyro biases, clock bias and drift, zenith
troposphere) plus keyed dynamic states (:class:`~coopnav_mav.core.ekf.ErrorState`):

* ``(sat, "amb")``  float carrier ambiguity (m), constant; added at acquisition from
  code-minus-carrier with a diffuse prior, reset on a slip (lock flag, slip flag, a
  time-differenced phase test, or a gated phase);
* ``(sat, "mp")``   code multipath, first-order Gauss-Markov of the receiver spec's
  ``mp_sigma_m``/``mp_tau_s`` (mode ``gm``, default).  The canyon's multipath (8 m, 120 s)
  is strongly correlated: as white noise the filter would average it down by
  ``sqrt(N)`` over N epochs and be badly over-confident.  Alternatives: ``inflate``
  (white, variance times ``(1 + a)/(1 - a)``, ``a = exp(-dt/tau)``: the long-run
  variance of an average of a GM sequence; consistent but throws away most of the code)
  and ``white`` (the paper's naive model, for comparison);
* ``(sat, "pmp")``  carrier-phase multipath, Gauss-Markov of ``mp_phase_sigma_m`` /
  ``mp_tau_s`` (mode ``gm``).  Only millimetres, but left white it is what breaks
  consistency: the phases pin the up/clock/troposphere combination so tightly that a
  correlated error of 2-3 mm, averaged as if independent, leaves the filter several times
  over-confident within minutes (measured: mean NEES 2.7 -> 14 in open sky).  The white
  alternative (``inflate``) needs ``sigma^2 (1 + a)/(1 - a)`` (2 cm for 2.7 mm, 30 s) and then
  loses the centimetre relative positioning the phases give;
* ``(sat, "orb")``  broadcast-orbit error along the line of sight, shared by code and
  phase, Gauss-Markov ``orbit_error_sigma_m`` / ``orbit_tau_s`` (the simulator's error is a
  sum of 6-24 h sinusoids: near-constant over a run, so it must not be white either);
* ``(("anchor", id), ...)`` the UWB anchor's reported-position error (mode ``gm``).  With
  the UGV's raw epoch and fix in the stream (in-process, or if the link forwards them) the
  *correlated* model of :mod:`~coopnav_mav.core.models.uwb_range`: the fix error is
  ``K eps`` and shares its orbit errors with the UAV's own ``orb`` states, plus GM vectors
  ``n0..n2`` (orbit errors of satellites only the UGV sees) and ``m0..m2`` (its
  multipath).  Needed for consistency: in open sky both vehicles see the same orbit
  errors, so the range says little about absolute position, and an independent-anchor
  model was over-confident (mean NEES 6.7).  Without the UGV's geometry: three ENU GM
  states ``e0..e2`` from its hacc/vacc.  Mode ``white`` adds the anchor's variance along
  the line of sight to the range variance instead (the issue's prescription; it averages
  a slowly varying error away, so it is over-confident).

UWB update: one iterated-EKF row (the line of sight at the posterior), with the
second-order range terms, deferred (counted ``uwb_deferred``) while the relative position
is too uncertain for a Gaussian update (the relative position ``dr + M x``, the UAV's error
minus the anchor's, with their cross-covariance from the states -- not the UAV's ``P`` plus
an independent hacc/vacc, which overstated the along-range uncertainty several times and let
the curvature test pass while the curvature bias dominated; canyon seed 17: mean NEES 13.5):
across the line of sight more than
``MAX_PERP_SIGMA_FRACTION`` (0.1) of the range, along it more than half of it, or a
curvature bias above a quarter of the innovation sigma.  Looser thresholds let the filter
pin the along-range position on a mis-pointed line of sight and become over-confident (the
4-satellite canyon: mean NEES 4.6 at 0.25 against 3.2 at 0.1).  The price: while GNSS
leaves the UAV's position uncertain by more than a tenth of the range the UWB waits;
a UGV 300 m out on the wall's normal in the building scenario is used throughout.

Propagation: the INS runs at the IMU rate (:class:`~coopnav_mav.core.ins.Strapdown`); the
core transition and noise are accumulated at ``cov_step_s`` (10 Hz) sub-steps with ``F``
frozen at each sub-step's mean specific force and applied to the full covariance only when
a measurement arrives (:class:`~coopnav_mav.core.process.CoreAccumulator`).  A unit test
shows the 10 Hz product matches 100 Hz propagation to < 1 % in every variance.

Start-up: the first GNSS epoch with a 3D standalone fix (or an earlier StandaloneFix)
initialises position, velocity and clock, with *diffuse* position/clock priors: the fix
was computed from the same code errors the filter then models as states, so trusting its
hacc/vacc as an independent prior would count the data twice.  Attitude comes from the
first Truth event (the scenario's initial attitude) or, without one, from levelling the
specific force and the heading of the fix velocity.  Fewer than ``min_sats`` satellites:
prediction only, flagged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from coopnav_mav.core import dop, ins, process
from coopnav_mav.core.atmosphere import STD_REL_HUMIDITY
from coopnav_mav.core.ekf import (
    CHI2_1DOF_P999,
    ErrorState,
    iterated_scalar_update,
    joseph_update,
)
from coopnav_mav.core.frames import LocalFrame, R_enu2ecef, R_ned2ecef, ecef2lla
from coopnav_mav.core.models import carrier, pseudorange, uwb_range
from coopnav_mav.core.process import ATT, BA, BG, CLK, DRIFT, N_CORE, POS, TROPO, VEL
from coopnav_mav.core.sensor_specs import (
    OPEN_SKY_GNSS,
    ClockSpec,
    GnssNoiseSpec,
    ImuSpec,
    UwbSpec,
)
from coopnav_mav.core.spp import solve_spp
from coopnav_mav.core.types import (
    GnssEpoch,
    ImuSample,
    StandaloneFix,
    Truth,
    UwbRange,
    VehicleState,
)

MULTIPATH_MODES = ("gm", "inflate", "white")
PHASE_MULTIPATH_MODES = ("gm", "inflate", "white")
ORBIT_MODES = ("gm", "white", "off")
ANCHOR_MODES = ("gm", "white", "off")
_G0 = 9.80665
_POS_COLS = np.array([6, 7, 8])
_ANCHOR_ENU = ("e0", "e1", "e2")  # anchor error, ENU, from its hacc/vacc
_ANCHOR_CORR = ("n0", "n1", "n2", "m0", "m1", "m2")  # non-common orbit, UGV multipath
_GNSS_CORE_COLS = np.array([6, 7, 8, CLK, TROPO])


@dataclass(frozen=True, slots=True)
class NavConfig:
    """Filter configuration; defaults follow the paper and the sensor specs' defaults."""

    imu: ImuSpec = field(default_factory=ImuSpec)
    clock: ClockSpec = field(default_factory=ClockSpec)
    gnss: GnssNoiseSpec = field(default_factory=GnssNoiseSpec)
    uwb: UwbSpec = field(default_factory=UwbSpec)
    ugv_gnss: GnssNoiseSpec = OPEN_SKY_GNSS  # the anchor's receiver (its fix errors)
    receiver: str = "uav"
    use_carrier: bool = True
    use_uwb: bool = True
    multipath_mode: str = "gm"
    phase_multipath_mode: str = "gm"
    orbit_mode: str = "gm"
    orbit_tau_s: float = 3.0 * 3600.0
    uwb_anchor_mode: str = "gm"
    uwb_anchor_correlated: bool = True  # use the UGV's fix geometry when it is known
    anchor_tau_s: float = 3.0 * 3600.0
    gate_code_chi2: float = CHI2_1DOF_P999
    gate_phase_chi2: float = CHI2_1DOF_P999
    gate_uwb_chi2: float = CHI2_1DOF_P999
    min_sats: int = 4
    el_mask_rad: float = 0.0  # on top of the receiver's own tracking mask
    cov_step_s: float = 0.1
    rel_humidity: float = STD_REL_HUMIDITY
    tropo_sigma_m: float = 0.05  # humidity 0.2-0.9 against the assumed 0.5: ~3-4 cm of zwd
    tropo_q_m2ps: float = 1e-9
    init_pos_sigma_m: float = 100.0
    init_vel_sigma_mps: float = 0.5
    init_vel_sigma_unknown_mps: float = 5.0
    init_clock_sigma_m: float = 100.0
    init_tilt_sigma_rad: float = math.radians(2.0)
    init_heading_sigma_rad: float = math.radians(5.0)
    amb_init_sigma_m: float = 30.0
    init_attitude_from_truth: bool = True
    scale_factor_noise: bool = True
    max_code_rejects: int = 3
    anchor_stale_s: float = 30.0

    def __post_init__(self) -> None:
        for name, val, allowed in (
            ("multipath_mode", self.multipath_mode, MULTIPATH_MODES),
            ("phase_multipath_mode", self.phase_multipath_mode, PHASE_MULTIPATH_MODES),
            ("orbit_mode", self.orbit_mode, ORBIT_MODES),
            ("uwb_anchor_mode", self.uwb_anchor_mode, ANCHOR_MODES),
        ):
            if val not in allowed:
                raise ValueError(f"NavConfig.{name}: {val!r} is not one of {', '.join(allowed)}")
        if not self.cov_step_s > 0:
            raise ValueError(f"NavConfig.cov_step_s: must be > 0, got {self.cov_step_s}")


@dataclass(frozen=True, slots=True, eq=False)
class NavSnapshot:
    """What the planner, the app and the dashboard read (copies: safe to keep)."""

    t_gps_s: float
    pos_ecef_m: np.ndarray
    vel_ecef_mps: np.ndarray
    q_b2e_wxyz: np.ndarray
    P: np.ndarray  # full error-state covariance
    state_keys: tuple  # keys of the dynamic states, in P's order after the 18 core ones
    pos_cov_enu_m2: np.ndarray  # (3, 3) at the current position
    lat_rad: float
    lon_rad: float
    h_m: float
    clock_bias_m: float
    clock_drift_mps: float
    tropo_zenith_m: float  # correction to the model's zenith delay
    accel_bias_mps2: np.ndarray
    gyro_bias_rps: np.ndarray
    pdop_gnss: float
    pdop_aug: float
    sats_used: tuple[str, ...]
    sats_gated: tuple[str, ...]
    sat_ids: tuple[str, ...]  # last epoch's satellites (rows of the arrays below)
    el_rad: np.ndarray
    code_residual_m: np.ndarray  # prior innovations (NaN: not used)
    code_test_ratio: np.ndarray
    phase_residual_m: np.ndarray
    phase_test_ratio: np.ndarray
    uwb_residual_m: float
    uwb_test_ratio: float
    counters: Mapping[str, int]
    health: Mapping[str, bool]

    @property
    def pos_sigma_enu_m(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.pos_cov_enu_m2), 0.0))


_COUNTERS = (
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
    "uwb",
    "uwb_used",
    "uwb_rejected",
    "uwb_refused",
    "uwb_deferred",
    "inits",
)


class Navigator:
    """The UAV's filter.  Feed it events (``on_event`` or the ``on_*`` methods) in time
    order; read :meth:`snapshot`, :meth:`geometry_enu` and :meth:`pos_enu`."""

    def __init__(self, config: NavConfig | None = None) -> None:
        self.cfg = config or NavConfig()
        c = self.cfg
        self._acc = process.CoreAccumulator(c.imu, c.clock, c.tropo_q_m2ps)
        self._ins: ins.Strapdown | None = None
        self._es: ErrorState | None = None
        self.counters: dict[str, int] = dict.fromkeys(_COUNTERS, 0)
        self._q_truth: np.ndarray | None = None
        self._lvl_f = [0.0, 0.0, 0.0]
        self._lvl_n = 0
        self._last_fix: StandaloneFix | None = None
        self._t_imu: float | None = None
        self._f_ref: list[float] | None = None
        self._w_ref: list[float] | None = None
        self._epoch_dt = 1.0
        self._t_epoch: float | None = None
        self._pref = _PhaseRef.empty()
        self._code_rejects: dict[str, int] = {}
        self._sats: tuple[str, ...] = ()
        self._used_pos_rot: np.ndarray = np.zeros((0, 3))
        self._used_ids: tuple[str, ...] = ()
        self._gated_ids: tuple[str, ...] = ()
        self._diag = _EpochDiag.empty()
        self._uwb_resid = math.nan
        self._uwb_ratio = math.nan
        self._ugv_pos: np.ndarray | None = None
        self._anchor_t: dict[int, float] = {}
        self._few_sats = False
        self._predict_only = True
        self._heading_guess = False
        sa = c.imu.accel_scale_sigma if c.scale_factor_noise else 0.0
        sg = c.imu.gyro_scale_sigma if c.scale_factor_noise else 0.0
        self._scale_a, self._scale_g = sa, sg
        self._q_extra = np.zeros(N_CORE)
        self._geom_lla: tuple[float, float, float] | None = None
        self._C_prev: np.ndarray | None = None
        self._anchor_epoch: GnssEpoch | None = None
        self._anchor_geom: _AnchorGeom | None = None
        self._anchor_basis: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._t_uwb_used = -math.inf

    # ----------------------------------------------------------------------------- events
    def on_event(self, ev) -> None:
        """Dispatch one event (ImuSample first: it is 100 of every 106)."""
        if isinstance(ev, ImuSample):
            self.on_imu(ev)
        elif isinstance(ev, GnssEpoch):
            self.on_gnss_epoch(ev)
        elif isinstance(ev, UwbRange):
            self.on_uwb_range(ev)
        elif isinstance(ev, StandaloneFix):
            self.on_fix(ev)
        elif isinstance(ev, Truth):
            self.on_truth(ev)
        elif isinstance(ev, VehicleState):
            self.on_vehicle_state(ev)

    @property
    def initialised(self) -> bool:
        return self._ins is not None

    def on_truth(self, tr: Truth) -> None:
        """Only the UAV's first truth attitude is used: the coarse attitude at start-up."""
        if (
            tr.vehicle == self.cfg.receiver
            and self._ins is None
            and self.cfg.init_attitude_from_truth
        ):
            self._q_truth = np.asarray(tr.q_b2e_wxyz, dtype=float).copy()

    def on_vehicle_state(self, vs: VehicleState) -> None:
        if vs.vehicle != self.cfg.receiver and np.all(np.isfinite(vs.pos_ecef_m)):
            self._ugv_pos = np.asarray(vs.pos_ecef_m, dtype=float).copy()

    def on_fix(self, fix: StandaloneFix) -> None:
        if fix.receiver == self.cfg.receiver:
            if fix.fix_type >= 3:
                self._last_fix = fix
        else:
            self._on_anchor_fix(fix)

    def on_imu(self, s: ImuSample) -> None:
        """Mechanise one sample; fold the covariance sub-step when one is due."""
        self.counters["imu"] += 1
        ins_ = self._ins
        if ins_ is None:
            f = s.f_b_mps2.tolist()
            self._lvl_f = [a + b for a, b in zip(self._lvl_f, f, strict=True)]
            self._lvl_n += 1
            self._t_imu = s.t_gps_s
            return
        dt = s.t_gps_s - ins_.t
        if dt <= 0.0:
            self.counters["imu_stale"] += 1
            return
        f = s.f_b_mps2.tolist()
        w = s.w_ib_b_rps.tolist()
        ins_.step(s.t_gps_s, dt, f[0], f[1], f[2], w[0], w[1], w[2])
        if ins_.acc_dt >= self.cfg.cov_step_s:
            self._substep(f, w)

    def _substep(self, f: list[float] | None = None, w: list[float] | None = None) -> None:
        ins_ = self._ins
        dv, dt = ins_.take_increments()
        if dt <= 0.0:
            return
        q_extra = None
        if f is not None and (self._scale_a > 0 or self._scale_g > 0):
            # scale-factor error s*x seen by a bias state: its change s*dx over the step
            fr, wr = self._f_ref, self._w_ref
            if fr is not None:
                q = self._q_extra
                sa, sg = self._scale_a, self._scale_g
                for i in range(3):
                    q[9 + i] = (sa * (f[i] - fr[i])) ** 2
                    q[12 + i] = (sg * (w[i] - wr[i])) ** 2
                q_extra = q
            self._f_ref, self._w_ref = f, w
        G = np.array(ins_._G).reshape(3, 3)
        C_now = ins_.dcm()
        # F's C at mid-sub-step: the body turns ~0.03 rad in 0.1 s of a turn
        C = C_now if self._C_prev is None else 0.5 * (self._C_prev + C_now)
        self._C_prev = C_now
        self._acc.substep(C, dv / dt, G, dt, q_extra)

    def _flush(self) -> None:
        """Apply the accumulated transition to the full covariance (and clock nominal)."""
        if self._ins.acc_dt > 0.0:
            self._substep()
        acc = self._acc
        if acc.dt > 0.0:
            es = self._es
            es.propagate(acc.Phi, acc.Q, acc.dt)
            es.x[CLK] += es.x[DRIFT] * acc.dt
            acc.reset()

    # ------------------------------------------------------------------------ start-up
    def _try_init(self, e: GnssEpoch) -> bool:
        fix = self._last_fix
        if fix is None or not np.all(np.isfinite(fix.pos_ecef_m)):
            fix = solve_spp(e)
        if fix.fix_type < 3 or not np.all(np.isfinite(fix.pos_ecef_m)):
            return False
        self._initialise(fix, e.t_gps_s)
        return True

    def _initialise(self, fix: StandaloneFix, t_gps_s: float) -> None:
        c = self.cfg
        pos = np.asarray(fix.pos_ecef_m, dtype=float)
        vel = np.asarray(fix.vel_ecef_mps, dtype=float)
        vel_known = bool(np.all(np.isfinite(vel)))
        if not vel_known:
            vel = np.zeros(3)
        lat, lon, _ = (float(v) for v in ecef2lla(pos))
        heading_sigma = c.init_heading_sigma_rad
        tilt_sigma = c.init_tilt_sigma_rad
        self._heading_guess = False
        if self._q_truth is not None:
            q = self._q_truth
        else:
            f = np.array(self._lvl_f) / max(self._lvl_n, 1)
            v_enu = vel @ R_enu2ecef(lat, lon)
            speed = float(np.hypot(v_enu[0], v_enu[1]))
            yaw = math.atan2(v_enu[0], v_enu[1]) if speed > 2.0 else 0.0
            if self._lvl_n == 0:
                f = np.array([0.0, 0.0, -_G0])
                tilt_sigma = math.radians(10.0)
            q = ins.level_attitude(f, yaw, lat, lon)
            heading_sigma = math.radians(20.0) if speed > 2.0 else math.pi / 2
            self._heading_guess = True
        t0 = t_gps_s
        self._ins = ins.Strapdown(t0, pos, vel, q)
        imu = c.imu
        var_ba = (
            imu.accel_bias_const_sigma_mps2**2
            + imu.accel_bias_instab_sigma_mps2**2
            + (_G0 * imu.accel_scale_sigma) ** 2
        )
        var_bg = imu.gyro_bias_const_sigma_rps**2 + imu.gyro_bias_instab_sigma_rps**2
        P0 = np.zeros((N_CORE, N_CORE))
        Rn = R_ned2ecef(lat, lon)
        P0[ATT, ATT] = Rn @ np.diag([tilt_sigma**2, tilt_sigma**2, heading_sigma**2]) @ Rn.T
        vs = c.init_vel_sigma_mps if vel_known else c.init_vel_sigma_unknown_mps
        P0[VEL, VEL] = np.eye(3) * vs**2
        # diffuse: well beyond what the fix's own geometry allows (PDOP * URE, times 5)
        g = c.gnss
        ure = math.sqrt(g.code_sigma_m**2 + g.mp_sigma_m**2 + g.orbit_error_sigma_m**2)
        pdop = fix.pdop if math.isfinite(fix.pdop) else 100.0
        s_pos = max(c.init_pos_sigma_m, 5.0 * pdop * ure)
        P0[POS, POS] = np.eye(3) * s_pos**2
        P0[BA, BA] = np.eye(3) * max(var_ba, 1e-12)
        P0[BG, BG] = np.eye(3) * max(var_bg, 1e-16)
        P0[CLK, CLK] = max(c.init_clock_sigma_m, s_pos) ** 2
        P0[DRIFT, DRIFT] = c.clock.init_drift_sigma_mps**2
        P0[TROPO, TROPO] = c.tropo_sigma_m**2
        x0 = np.zeros(N_CORE)
        x0[CLK] = fix.clock_bias_m if math.isfinite(fix.clock_bias_m) else 0.0
        self._es = ErrorState(P0, x0)
        self._acc.reset()
        self._f_ref = self._w_ref = None
        self._C_prev = None
        self._sats = ()
        self._pref = _PhaseRef.empty()
        self._code_rejects = {}
        self._anchor_t = {}
        self._anchor_basis = {}
        self._t_epoch = None
        self.counters["inits"] += 1

    # ---------------------------------------------------------------------------- GNSS
    def on_gnss_epoch(self, e: GnssEpoch) -> None:
        c = self.cfg
        if e.receiver != c.receiver:
            self._on_anchor_epoch(e)
            return
        self.counters["gnss_epochs"] += 1
        if self._ins is None and not self._try_init(e):
            self._predict_only = True
            return
        self._flush()
        ins_, es = self._ins, self._es
        if self._t_epoch is not None and e.t_gps_s > self._t_epoch:
            self._epoch_dt = e.t_gps_s - self._t_epoch
        self._t_epoch = e.t_gps_s

        ok = (
            np.isfinite(e.pseudorange_m)
            & np.all(np.isfinite(e.sat_pos_ecef_m), axis=1)
            & np.isfinite(e.sat_clock_m)
        )
        r = np.array(ins_.r) + np.array(ins_.v) * (e.t_gps_s - ins_.t)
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
        self._sync_states(ids, code, phase, has_phase, lock, e.slip[sel])
        n = len(ids)
        self._sats = ids

        # predictions
        x = es.x
        i_mp = es.indices((s, "mp") for s in ids)
        i_orb = es.indices((s, "orb") for s in ids)
        i_amb = es.indices((s, "amb") for s in ids)
        i_pmp = es.indices((s, "pmp") for s in ids)
        xe = np.append(x, 0.0)  # index -1 reads 0 for absent states
        orb = xe[i_orb]
        code_pred = pseudorange.predict(geom, satclk, x[CLK], x[TROPO], xe[i_mp] + orb)
        phase0_pred = pseudorange.predict(geom, satclk, x[CLK], x[TROPO], orb + xe[i_pmp])
        y_code = code - code_pred
        resid_phase = phase - phase0_pred  # phase minus everything but the ambiguity
        use_ph = has_phase & (i_amb >= 0)
        y_phase = resid_phase - xe[i_amb]

        # data-driven slip test on time-differenced phase (tracked, locked satellites)
        pref = self._pref
        if c.use_carrier and pref.ids:
            j_prev = pref.lookup(ids)
            cont = use_ph & lock & (j_prev >= 0)
            if np.count_nonzero(cont) >= 3:
                kk = np.flatnonzero(cont)
                prev = pref.resid[j_prev[kk]]
                Pvv = es.P[VEL, VEL]
                u = geom.u_ecef[kk]
                var = self._epoch_dt**2 * np.einsum("ij,jk,ik->i", u, Pvv, u)
                var += 2.0 * carrier.noise(c.gnss.phase_sigma_m, self._phase_mp_white(), 1)[0]
                slip, _ = carrier.time_difference_slips(resid_phase[kk], prev, np.sqrt(var))
                for k in kk[slip]:
                    self._reset_amb(ids[k], phase[k], code[k], xe[i_mp[k]])
                    self.counters["slips_detected"] += 1
                if np.any(slip):
                    y_phase[kk[slip]] = resid_phase[kk[slip]] - es.x[i_amb[kk[slip]]]

        self._few_sats = n < c.min_sats
        el = geom.el_rad
        diag = _EpochDiag.nan(ids, el)
        if n < c.min_sats:
            self._predict_only = True
            self.counters["predict_only"] += 1
            self._diag = diag
            self._used_ids, self._gated_ids = (), ()
            self._store_geometry(geom, np.zeros(n, dtype=bool))
            self._pref = _PhaseRef.empty()
            return

        # measurement rows: n codes, then the phases with an ambiguity state
        kph = np.flatnonzero(use_ph)
        m_c, m_p = n, kph.size
        m = m_c + m_p
        J = pseudorange.jacobian(geom)
        dyn_idx = np.concatenate(
            (i_mp[i_mp >= 0], i_orb[i_orb >= 0], i_amb[kph], i_pmp[kph][i_pmp[kph] >= 0])
        ).astype(np.int64)
        cols = np.concatenate((_GNSS_CORE_COLS, np.unique(dyn_idx)))
        H = np.zeros((m, es.n))
        rows_c = np.arange(m_c)
        H[:m_c, 6:9] = J[:, :3]
        H[:m_c, CLK] = 1.0
        H[:m_c, TROPO] = J[:, 4]
        okm = i_mp >= 0
        H[rows_c[okm], i_mp[okm]] = 1.0
        oko = i_orb >= 0
        H[rows_c[oko], i_orb[oko]] = 1.0
        rows_p = m_c + np.arange(m_p)
        H[m_c:, 6:9] = J[kph, :3]
        H[m_c:, CLK] = 1.0
        H[m_c:, TROPO] = J[kph, 4]
        H[rows_p, i_amb[kph]] = 1.0
        okp = i_orb[kph] >= 0
        H[rows_p[okp], i_orb[kph][okp]] = 1.0
        okq = i_pmp[kph] >= 0
        H[rows_p[okq], i_pmp[kph][okq]] = 1.0
        y = np.concatenate((y_code, y_phase[kph]))
        rvar = np.concatenate(
            (
                pseudorange.noise(el, c.gnss.code_sigma_m, self._code_white_extra()),
                carrier.noise(c.gnss.phase_sigma_m, self._phase_mp_white(), m_p),
            )
        )
        if c.orbit_mode == "white":
            rvar += c.gnss.orbit_error_sigma_m**2
        gate = np.concatenate((np.full(m_c, c.gate_code_chi2), np.full(m_p, c.gate_phase_chi2)))
        res = joseph_update(es.P, H, y, rvar, gate, cols)
        es.P = res.P
        # ambiguity-free phase residuals for next epoch's slip test, kept at the latest
        # state: _feedback moves them with every correction (this one and any UWB update)
        kref = kph[res.accepted[m_c:]]
        self._pref = _PhaseRef(
            tuple(ids[k] for k in kref), geom.u_ecef[kref], geom.tropo_map[kref], resid_phase[kref]
        )
        self._feedback(res.dx)

        # bookkeeping of the outcome
        acc_c, acc_p = res.accepted[:m_c], res.accepted[m_c:]
        self.counters["gnss_updates"] += 1
        self.counters["code_used"] += int(np.count_nonzero(acc_c))
        self.counters["code_rejected"] += int(m_c - np.count_nonzero(acc_c))
        self.counters["phase_used"] += int(np.count_nonzero(acc_p))
        self.counters["phase_rejected"] += int(m_p - np.count_nonzero(acc_p))
        diag.code_res[:] = res.innovation[:m_c]
        diag.code_ratio[:] = res.test_ratio[:m_c]
        diag.phase_res[kph] = res.innovation[m_c:]
        diag.phase_ratio[kph] = res.test_ratio[m_c:]
        self._diag = diag
        gated = np.zeros(n, dtype=bool)
        gated[~acc_c] = True
        gated[kph[~acc_p]] = True
        used = np.zeros(n, dtype=bool)
        used[acc_c] = True
        self._used_ids = tuple(ids[k] for k in np.flatnonzero(used))
        self._gated_ids = tuple(ids[k] for k in np.flatnonzero(gated))
        self._predict_only = not np.any(res.accepted)
        self._store_geometry(geom, used)
        # a gated phase is a slip until shown otherwise: restart its ambiguity
        for j in np.flatnonzero(~acc_p):
            k = kph[j]
            self._reset_amb(ids[k], phase[k], code[k], es.x[i_mp[k]] if i_mp[k] >= 0 else 0.0)
            self.counters["amb_resets_gated"] += 1
        for k in range(n):
            s = ids[k]
            if acc_c[k]:
                self._code_rejects[s] = 0
            else:
                self._code_rejects[s] = self._code_rejects.get(s, 0) + 1
                if self._code_rejects[s] >= c.max_code_rejects and (s, "mp") in es:
                    es.reset((s, "mp"), 0.0, c.gnss.mp_sigma_m**2)
                    self._code_rejects[s] = 0

    def _phase_mp_white(self) -> float:
        """The phase multipath sigma left in the white phase noise (0 when it is a state)."""
        g, mode = self.cfg.gnss, self.cfg.phase_multipath_mode
        if mode == "gm":
            return 0.0
        if mode == "white":
            return g.mp_phase_sigma_m
        a = process.gm_decay(g.mp_tau_s, self._epoch_dt)
        return g.mp_phase_sigma_m * math.sqrt((1.0 + a) / max(1.0 - a, 1e-9))

    def _code_white_extra(self) -> float:
        g, mode = self.cfg.gnss, self.cfg.multipath_mode
        if mode == "gm":
            return 0.0
        if mode == "white":
            return g.mp_sigma_m**2
        a = process.gm_decay(g.mp_tau_s, self._epoch_dt)
        return g.mp_sigma_m**2 * (1.0 + a) / max(1.0 - a, 1e-9)

    def _sync_states(self, ids, code, phase, has_phase, lock, slip_flag) -> None:
        """Remove lost satellites' states, add new ones', reset slipped ambiguities."""
        c, es = self.cfg, self._es
        now = set(ids)
        lost = [s for s in self._sats if s not in now]
        if lost:
            es.remove([k for k in es.keys if isinstance(k, tuple) and k[0] in lost])
            for s in lost:
                self._code_rejects.pop(s, None)
        new_keys, x0, var0, tau, sig = [], [], [], [], []
        g = c.gnss
        for k, s in enumerate(ids):
            if c.multipath_mode == "gm" and (s, "mp") not in es and g.mp_sigma_m > 0:
                new_keys.append((s, "mp"))
                x0.append(0.0)
                var0.append(g.mp_sigma_m**2)
                tau.append(g.mp_tau_s)
                sig.append(g.mp_sigma_m)
            if c.orbit_mode == "gm" and (s, "orb") not in es and g.orbit_error_sigma_m > 0:
                new_keys.append((s, "orb"))
                x0.append(0.0)
                var0.append(g.orbit_error_sigma_m**2)
                tau.append(c.orbit_tau_s)
                sig.append(g.orbit_error_sigma_m)
            pm = c.phase_multipath_mode == "gm" and g.mp_phase_sigma_m > 0
            if has_phase[k] and pm and (s, "pmp") not in es:
                new_keys.append((s, "pmp"))
                x0.append(0.0)
                var0.append(g.mp_phase_sigma_m**2)
                tau.append(g.mp_tau_s)
                sig.append(g.mp_phase_sigma_m)
            if has_phase[k] and (s, "amb") not in es:
                new_keys.append((s, "amb"))
                x0.append(float(carrier.ambiguity_init(phase[k], code[k])))
                var0.append(c.amb_init_sigma_m**2)
                tau.append(math.inf)
                sig.append(0.0)
        if new_keys:
            es.add(new_keys, np.array(x0), np.array(var0), np.array(tau), np.array(sig))
        for k, s in enumerate(ids):
            key = (s, "amb")
            if key not in es:
                continue
            if not has_phase[k]:
                es.remove([key, (s, "pmp")])
                self._pref.drop(s)
            elif not lock[k] and s in set(self._sats):
                i_mp = es.index((s, "mp"))
                self._reset_amb(s, phase[k], code[k], es.x[i_mp] if i_mp is not None else 0.0)
                self.counters["slips_flagged"] += 1

    def _reset_amb(self, sat: str, phase_m: float, code_m: float, code_bias_m: float) -> None:
        es = self._es
        x0 = float(carrier.ambiguity_init(phase_m, code_m, code_bias_m))
        es.reset((sat, "amb"), x0, self.cfg.amb_init_sigma_m**2)
        self._pref.drop(sat)

    def _feedback(self, dx: np.ndarray) -> None:
        """Closed loop: correct the INS and the nominal states; the error state is zero."""
        if not np.any(dx):
            return
        self._ins.correct(dx[ATT], dx[VEL], dx[POS], dx[BA], dx[BG])
        es = self._es
        es.x[CLK:] += dx[CLK:]
        pref = self._pref
        if pref.ids:
            i_orb = es.indices((s, "orb") for s in pref.ids)
            i_pmp = es.indices((s, "pmp") for s in pref.ids)
            d_sat = np.where(i_orb >= 0, dx[i_orb], 0.0) + np.where(i_pmp >= 0, dx[i_pmp], 0.0)
            pref.resid -= -pref.u @ dx[POS] + dx[CLK] + pref.m * dx[TROPO] + d_sat

    def _store_geometry(self, geom: pseudorange.GnssGeometry, used: np.ndarray) -> None:
        self._used_pos_rot = geom.rx_pos_ecef_m + geom.u_ecef[used] * geom.range_m[used, None]
        self._geom_lla = (geom.lat_rad, geom.lon_rad, geom.h_m)

    # ----------------------------------------------------------------------------- UWB
    def _on_anchor_epoch(self, e: GnssEpoch) -> None:
        self._anchor_epoch = e

    def _on_anchor_fix(self, fix: StandaloneFix) -> None:
        """The UGV's fix geometry (its satellites' sensitivity ``K``) for the correlated
        anchor model; needs the UGV's raw epoch of the same instant."""
        e = self._anchor_epoch
        if e is None or abs(e.t_gps_s - fix.t_gps_s) > 1e-6 or fix.fix_type < 3:
            return
        used = set(fix.sat_ids_used)
        sel = [i for i, s in enumerate(e.sat_ids) if s in used]
        if len(sel) < 4:
            return
        try:
            K, m = uwb_range.anchor_sensitivity(e.sat_pos_ecef_m[sel], fix.pos_ecef_m)
        except (ValueError, np.linalg.LinAlgError):
            return
        ids = tuple(e.sat_ids[i] for i in sel)
        pos = np.asarray(fix.pos_ecef_m, float).copy()
        lat, lon, _ = ecef2lla(pos)
        self._anchor_geom = _AnchorGeom(pos, ids, K, m, R_enu2ecef(float(lat), float(lon)))

    def on_uwb_range(self, u: UwbRange) -> None:
        c = self.cfg
        self.counters["uwb"] += 1
        a = np.asarray(u.anchor_pos_ecef_m, dtype=float)
        if np.all(np.isfinite(a)):
            self._ugv_pos = a.copy()
        if self._ins is None or not c.use_uwb:
            return
        if not (math.isfinite(u.range_m) and np.all(np.isfinite(a)) and u.range_m >= 0.0):
            self.counters["uwb_refused"] += 1
            return
        self._flush()
        ins_, es = self._ins, self._es
        r = np.array(ins_.r) + np.array(ins_.v) * (u.t_gps_s - ins_.t)
        if float(np.linalg.norm(r - a)) < uwb_range.MIN_RANGE_M:
            self.counters["uwb_refused"] += 1
            return
        lat, lon, _ = self._geom_lla if self._geom_lla is not None else ecef2lla(r)
        R = R_enu2ecef(float(lat), float(lon))
        bias, _ = uwb_range.bias(c.uwb, u.los)
        _, u0 = uwb_range.predict(r, a, None, None, bias)
        # the anchor's error as a linear function of states: true anchor = a - M x[cols]
        cols = np.zeros(0, dtype=np.int64)
        M = np.zeros((3, 0))
        ag = self._anchor_geom
        var_white = None
        if (
            c.uwb_anchor_mode == "gm"
            and c.uwb_anchor_correlated
            and ag is not None
            and np.allclose(ag.pos, a, atol=1e-6)
        ):
            cols, M = self._anchor_correlated(u, ag)
            rvar = uwb_range.noise(c.uwb, u.range_sigma_m, u.los)
            rvar += c.ugv_gnss.code_sigma_m**2 * float(np.sum((u0 @ ag.K) ** 2))
        else:
            var_enu = uwb_range.anchor_var_enu(u.anchor_hacc_m, u.anchor_vacc_m)
            if not np.all(np.isfinite(var_enu)):
                var_enu = np.full(3, 100.0)
            if c.uwb_anchor_mode == "gm":
                cols, white_frac = self._anchor_enu_states(u.anchor_id, var_enu, u.t_gps_s)
                M = -R  # the ENU states e are "true anchor = a + R e"
                var_white = var_enu * white_frac
            elif c.uwb_anchor_mode == "white":
                var_white = var_enu
            rvar = uwb_range.noise(c.uwb, u.range_sigma_m, u.los, u0, R, var_white)
        es = self._es
        # linearisation guard and second-order terms from the relative-position uncertainty:
        # the covariance of ``dr + M x[cols]`` (the UAV's error minus the anchor's, from the
        # states, with their cross-covariance: in the correlated model both carry the same
        # orbit errors) plus the anchor's white share -- the uncertainty the update itself
        # sees.  Adding the anchor's hacc/vacc to the UAV's P as if independent overstated
        # it (1-2 m along the line of sight against a true 0.3-1 m), so the curvature test
        # below passed while the curvature bias dominated the along-range error budget.
        # ``var_rel_white``: the part of P_rel along the line of sight already in ``rvar``
        if cols.size:
            P_pc = es.P[POS][:, cols] @ M.T
            P_rel = es.P[POS, POS] + P_pc + P_pc.T + M @ es.P[np.ix_(cols, cols)] @ M.T
            if var_white is not None:
                P_w = (R * var_white) @ R.T
            else:
                P_w = c.ugv_gnss.code_sigma_m**2 * (ag.K @ ag.K.T)
            P_rel += P_w
            var_rel_white = float(u0 @ P_w @ u0)
        else:
            var_anc = uwb_range.anchor_var_enu(u.anchor_hacc_m, u.anchor_vacc_m)
            var_anc = np.where(np.isfinite(var_anc), var_anc, 100.0)
            P_rel = es.P[POS, POS] + (R * var_anc) @ R.T
            var_rel_white = 0.0
            if var_white is not None:
                var_rel_white = float(u0 @ ((R * var_white) @ R.T) @ u0)
        rho = float(np.linalg.norm(r - a))
        v_along, v_perp = uwb_range.split_variance(u0, P_rel)
        if (
            v_perp > (uwb_range.MAX_PERP_SIGMA_FRACTION * rho) ** 2
            or v_along > (uwb_range.MAX_ALONG_SIGMA_FRACTION * rho) ** 2
        ):
            self.counters["uwb_deferred"] += 1
            return
        b2, v2 = uwb_range.curvature(u0, rho, P_rel)
        s_lin = math.sqrt(max(float(u0 @ P_rel @ u0) - var_rel_white, 0.0) + rvar)
        if b2 > uwb_range.MAX_CURVATURE_FRACTION * s_lin:
            self.counters["uwb_deferred"] += 1
            return
        x_cols = es.x[cols]
        n = es.n

        def row(delta: np.ndarray) -> tuple[float, np.ndarray]:
            d = r + delta[POS] - a + M @ (x_cols + delta[cols])
            dist = float(np.sqrt(d @ d))
            uu = d / dist
            h = np.zeros(n)
            h[POS] = uu
            h[cols] += uu @ M
            return dist + bias + b2, h

        res = iterated_scalar_update(
            es.P, row, u.range_m, rvar + v2, c.gate_uwb_chi2, uwb_range.N_ITER
        )
        self._uwb_resid = float(res.innovation[0])
        self._uwb_ratio = float(res.test_ratio[0])
        if res.accepted[0]:
            es.P = res.P
            self._feedback(res.dx)
            self.counters["uwb_used"] += 1
            self._t_uwb_used = u.t_gps_s
        else:
            self.counters["uwb_rejected"] += 1

    def _anchor_keys(self, anchor_id: int, kinds: tuple[str, ...]) -> list:
        return [(("anchor", anchor_id), k) for k in kinds]

    def _anchor_refresh(self, anchor_id: int, t: float, keep: tuple[str, ...]) -> None:
        """Drop the anchor's states after a gap, and those of the other anchor model."""
        es = self._es
        every = _ANCHOR_ENU + _ANCHOR_CORR
        t_last = self._anchor_t.get(anchor_id)
        stale = t_last is not None and t - t_last > self.cfg.anchor_stale_s
        drop = [k for k in every if stale or k not in keep]
        es.remove(self._anchor_keys(anchor_id, tuple(drop)))
        if stale:
            self._anchor_basis.pop(anchor_id, None)
        self._anchor_t[anchor_id] = t

    def _anchor_gm(self, keys: list, sigma: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
        es = self._es
        if keys[0] not in es:
            es.add(keys, np.zeros(len(keys)), sigma**2, tau_s, sigma)
        else:
            for k, key in enumerate(keys):
                es.set_sigma(key, float(sigma[k]))
        return es.indices(keys)

    def _anchor_correlated(self, u: UwbRange, ag: _AnchorGeom) -> tuple[np.ndarray, np.ndarray]:
        """States and map of the correlated anchor model (uwb_range docstring): the UGV's
        fix error is ``e = M x[cols]`` (ECEF), true anchor = reported - e.

        ``e = K eps``.  Orbit errors of satellites the UAV tracks are its own states
        (columns ``K_j``), the troposphere its zenith state (``K m``); the rest,
        ``K_nc o_nc``, and the UGV's multipath ``K mp`` are two 3-vectors of Gauss-Markov
        states.  As vectors they stay right when the line of sight swings round (a single
        along-range bias would not); each is expressed in the principal axes of its
        covariance ``K Sigma K^T`` (fixed when the states are created), so that three
        independent GM states carry the full 3x3 covariance."""
        c, es = self.cfg, self._es
        g = c.ugv_gnss
        self._anchor_refresh(u.anchor_id, u.t_gps_s, _ANCHOR_CORR)
        i_orb = es.indices((s, "orb") for s in ag.ids)
        common = i_orb >= 0
        K = ag.K
        S_nc = c.gnss.orbit_error_sigma_m**2 * (K[:, ~common] @ K[:, ~common].T)
        S_mp = g.mp_sigma_m**2 * (K @ K.T)
        keys = self._anchor_keys(u.anchor_id, _ANCHOR_CORR)
        basis = self._anchor_basis.get(u.anchor_id)
        if keys[0] not in es or basis is None:
            basis = (np.linalg.eigh(S_nc)[1], np.linalg.eigh(S_mp)[1])
            self._anchor_basis[u.anchor_id] = basis
        Vn, Vm = basis
        var = np.concatenate(
            (np.einsum("ij,ik,kj->j", Vn, S_nc, Vn), np.einsum("ij,ik,kj->j", Vm, S_mp, Vm))
        )
        sig = np.sqrt(np.maximum(var, 0.0))
        tau = np.concatenate((np.full(3, c.orbit_tau_s), np.full(3, g.mp_tau_s)))
        idx = self._anchor_gm(keys, sig, tau)
        i_orb = es.indices((s, "orb") for s in ag.ids)  # indices after any growth
        cols = np.concatenate((i_orb[common], [TROPO], idx)).astype(np.int64)
        M = np.column_stack((K[:, common], K @ ag.tropo_map, Vn, Vm))
        return cols, M

    def _anchor_enu_states(self, anchor_id: int, var_enu: np.ndarray, t: float):
        """Without the UGV's fix geometry: three GM states for the anchor's ENU error with
        its reported accuracy; the code-noise share of that variance stays white."""
        c = self.cfg
        g = c.ugv_gnss
        tot = g.code_sigma_m**2 + g.mp_sigma_m**2 + g.orbit_error_sigma_m**2
        white = (g.code_sigma_m**2 + g.mp_sigma_m**2) / tot if tot > 0 else 1.0
        self._anchor_refresh(anchor_id, t, _ANCHOR_ENU)
        keys = self._anchor_keys(anchor_id, _ANCHOR_ENU)
        sig = np.sqrt(var_enu * (1.0 - white))
        idx = self._anchor_gm(keys, sig, np.full(3, c.anchor_tau_s))
        return idx, white

    # ------------------------------------------------------------------------- outputs
    def geometry_enu(self) -> np.ndarray:
        """``G`` (N, 4) of the satellites used at the last epoch, ENU at the current
        position (:func:`coopnav_mav.core.dop.geometry_matrix`, one clock column)."""
        if self._ins is None or self._used_pos_rot.shape[0] == 0:
            return np.zeros((0, 4))
        r = np.array(self._ins.r)
        lat, lon, _ = ecef2lla(r)
        d = self._used_pos_rot - r
        u = d / np.linalg.norm(d, axis=1)[:, None]
        return dop.geometry_matrix(u @ R_enu2ecef(float(lat), float(lon)))

    def pos_enu(self, frame: LocalFrame) -> np.ndarray:
        """Current position in ``frame``'s ENU (m); NaN before start-up."""
        if self._ins is None:
            return np.full(3, np.nan)
        return frame.ecef2enu(np.array(self._ins.r))

    def snapshot(self) -> NavSnapshot:
        """A copy of the filter's state and diagnostics (covariance propagated to now)."""
        cnt = MappingProxyType(dict(self.counters))
        d = self._diag
        if self._ins is None:
            nan3 = np.full(3, np.nan)
            return NavSnapshot(
                t_gps_s=self._t_imu if self._t_imu is not None else math.nan,
                pos_ecef_m=nan3, vel_ecef_mps=nan3.copy(), q_b2e_wxyz=np.full(4, np.nan),
                P=np.zeros((0, 0)), state_keys=(), pos_cov_enu_m2=np.full((3, 3), np.nan),
                lat_rad=math.nan, lon_rad=math.nan, h_m=math.nan,
                clock_bias_m=math.nan, clock_drift_mps=math.nan, tropo_zenith_m=math.nan,
                accel_bias_mps2=nan3.copy(), gyro_bias_rps=nan3.copy(),
                pdop_gnss=math.inf, pdop_aug=math.inf, sats_used=(), sats_gated=(),
                sat_ids=d.ids, el_rad=d.el, code_residual_m=d.code_res,
                code_test_ratio=d.code_ratio, phase_residual_m=d.phase_res,
                phase_test_ratio=d.phase_ratio, uwb_residual_m=math.nan,
                uwb_test_ratio=math.nan, counters=cnt, health=self._health(),
            )  # fmt: skip
        ins_, es = self._ins, self._es
        pos = ins_.pos()
        lat, lon, h = (float(v) for v in ecef2lla(pos))
        R = R_enu2ecef(lat, lon)
        P = self._P_now()
        G = self.geometry_enu()
        pd = dop.dops(G).pdop if G.shape[0] else math.inf
        pa = pd
        if G.shape[0] and self._ugv_pos is not None:
            dv = pos - self._ugv_pos
            nrm = float(np.linalg.norm(dv))
            if nrm > uwb_range.MIN_RANGE_M:
                pa = float(dop.augmented_pdop_batch(G, (dv / nrm @ R)[None, :])[0])
        return NavSnapshot(
            t_gps_s=ins_.t,
            pos_ecef_m=pos,
            vel_ecef_mps=ins_.vel(),
            q_b2e_wxyz=ins_.quat(),
            P=P,
            state_keys=tuple(es.keys),
            pos_cov_enu_m2=R.T @ P[POS, POS] @ R,
            lat_rad=lat,
            lon_rad=lon,
            h_m=h,
            clock_bias_m=float(es.x[CLK] + es.x[DRIFT] * (self._acc.dt + ins_.acc_dt)),
            clock_drift_mps=float(es.x[DRIFT]),
            tropo_zenith_m=float(es.x[TROPO]),
            accel_bias_mps2=np.array(ins_.ba),
            gyro_bias_rps=np.array(ins_.bg),
            pdop_gnss=float(pd),
            pdop_aug=float(pa),
            sats_used=self._used_ids,
            sats_gated=self._gated_ids,
            sat_ids=d.ids,
            el_rad=d.el.copy(),
            code_residual_m=d.code_res.copy(),
            code_test_ratio=d.code_ratio.copy(),
            phase_residual_m=d.phase_res.copy(),
            phase_test_ratio=d.phase_ratio.copy(),
            uwb_residual_m=self._uwb_resid,
            uwb_test_ratio=self._uwb_ratio,
            counters=cnt,
            health=self._health(),
        )

    def _health(self) -> Mapping[str, bool]:
        return MappingProxyType(
            {
                "initialised": self._ins is not None,
                "predict_only": self._predict_only,
                "few_sats": self._few_sats,
                "heading_guessed": self._heading_guess,
                "uwb_active": self._ins is not None and self._ins.t - self._t_uwb_used < 5.0,
            }
        )

    # convenience for tests and tools
    def position(self) -> np.ndarray:
        return np.full(3, np.nan) if self._ins is None else self._ins.pos()

    def pos_cov_ecef(self) -> np.ndarray:
        """Position covariance (ECEF, m^2) propagated to the last covariance sub-step."""
        if self._ins is None:
            return np.full((3, 3), np.nan)
        return self._P_now()[POS, POS]

    def _P_now(self) -> np.ndarray:
        """The covariance propagated through the sub-steps folded so far, without touching
        the filter (reading a snapshot must not change the numbers of a run)."""
        acc = self._acc
        if acc.dt <= 0.0:
            return self._es.P.copy()
        return self._es.propagated(acc.Phi, acc.Q, acc.dt)


@dataclass(frozen=True, slots=True, eq=False)
class _AnchorGeom:
    """The UGV's last fix: its position, satellites, sensitivity ``K`` (3, n) and m(el)."""

    pos: np.ndarray
    ids: tuple[str, ...]
    K: np.ndarray
    tropo_map: np.ndarray
    R_enu2ecef: np.ndarray


@dataclass(slots=True, eq=False)
class _PhaseRef:
    """Last epoch's phase minus its prediction without ambiguity, per satellite, with the
    lines of sight and mapping values that move it when the state is corrected."""

    ids: tuple[str, ...]
    u: np.ndarray
    m: np.ndarray
    resid: np.ndarray

    @classmethod
    def empty(cls) -> _PhaseRef:
        return cls((), np.zeros((0, 3)), np.zeros(0), np.zeros(0))

    def lookup(self, ids: tuple[str, ...]) -> np.ndarray:
        pos = {s: j for j, s in enumerate(self.ids)}
        return np.fromiter((pos.get(s, -1) for s in ids), dtype=np.int64, count=len(ids))

    def drop(self, sat: str) -> None:
        if sat in self.ids:
            keep = np.array([s != sat for s in self.ids])
            self.ids = tuple(s for s in self.ids if s != sat)
            self.u, self.m, self.resid = self.u[keep], self.m[keep], self.resid[keep]


@dataclass(slots=True, eq=False)
class _EpochDiag:
    ids: tuple[str, ...]
    el: np.ndarray
    code_res: np.ndarray
    code_ratio: np.ndarray
    phase_res: np.ndarray
    phase_ratio: np.ndarray

    @classmethod
    def nan(cls, ids: tuple[str, ...], el: np.ndarray) -> _EpochDiag:
        n = len(ids)
        return cls(ids, np.asarray(el, float).copy(), *(np.full(n, np.nan) for _ in range(4)))

    @classmethod
    def empty(cls) -> _EpochDiag:
        return cls.nan((), np.zeros(0))
