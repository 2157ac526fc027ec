"""Start-up: the first position from pseudoranges *and* UWB ranges, the attitude, ``P0``.

Position (the paper's Eq. 9 rows in the start-up solution): weighted Gauss-Newton on

    P_i + sat_clock_i - T0_i = |R3(w tau_i) p_i - r| + b         (each satellite, m)
    z_j - beta_j             = |r - a_j|                          (each UWB range, m)

unknowns ``r`` (ECEF) and the clock ``b``, the rows built by the measurement models'
own geometry (:mod:`coopnav_mav.core.models.pseudorange`).  Four rows in all are enough,
so three satellites and one range start the filter where a GNSS-only fix cannot.  Weights:
a satellite's user-range error (code noise, its elevation's multipath, the SISRE), a range's
radio noise plus the anchor's reported accuracy along the line of sight.  With four or more
satellites the iteration starts from the receiver's own fix (or an SPP); with fewer, from
points around the anchor, and where the rows leave two solutions (three satellites and one
range: the range's sphere cuts the satellites' curve twice) the higher one is taken -- the
UAV flies above its UGV (documented assumption; the filter corrects a wrong choice only
through later geometry).

Attitude: an ATTITUDE report (the autopilot's AHRS) when one arrived; else levelling of
the mean specific force since power-up with the heading of the GNSS velocity (when faster
than ``heading_from_velocity_mps``) or a wide heading prior.

Covariance: *diffuse* position and clock priors (the start-up solution was computed from
the same code errors the filter then models as states, so its own covariance would count
the data twice): ``max(init_pos_sigma_m, 5 PDOP URE)``.

Without a GNSS receiver (``NavConfig.use_gnss`` False, indoors) the start is the vehicle's
own fix, given as a real one would be given it -- a surveyed start pad, an external
positioning system's GPS_RAW_INT -- with its stated accuracy (:func:`fix_solution`): its
position covariance is the fix's (``hacc_m``, ``vacc_m`` about the local vertical), not a
diffuse prior, since no later code rows will fix the position.

:class:`StartUp` gathers what the start uses until the filter starts: the levelling of the
IMU's specific force, the UAV's last fix and attitude report, and the epoch held with its
instant's ranges until they are all in (its UWB range comes after it in every stream).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core import dop, ins
from coopnav_mav.core.frames import R_enu2ecef, R_ned2ecef, ecef2lla
from coopnav_mav.core.models import pseudorange, uwb_range
from coopnav_mav.core.nav.motion import accel_shape
from coopnav_mav.core.process import ATT, BA, BG, CLK, DRIFT, N_CORE, POS, TROPO, VEL
from coopnav_mav.core.sensor_specs import multipath_scale
from coopnav_mav.core.spp import solve_spp
from coopnav_mav.core.types import AttitudeReport, GnssEpoch, StandaloneFix, UwbRange

G0_MPS2 = 9.80665
N_ITER = 12
CONVERGED_M = 1e-3
COND_MAX = 1e10
START_ELEVATIONS_DEG = (10.0, 35.0, 60.0, 85.0)
START_AZIMUTHS = 8
SAME_SOLUTION_M = 1.0
DRIFT_FROM_DOPPLER_SIGMA_MPS = 1.0
"""The start-up clock drift's sigma when the fix's Doppler solution gave it."""
BELOW_ANCHOR_M = 5.0
"""A start-up solution more than this below the anchor (the UGV on the ground) is the
mirror image of the real one and is discarded."""


@dataclass(frozen=True, slots=True, eq=False)
class InitSolution:
    """The start-up position (ECEF), clock, velocity (NaN when unknown) and geometry."""

    pos_ecef_m: np.ndarray
    clock_bias_m: float
    vel_ecef_mps: np.ndarray
    pdop: float
    clock_drift_mps: float  # NaN when no Doppler solution
    n_sats: int
    n_ranges: int
    pos_cov_ecef_m2: np.ndarray | None = None  # a given start's (a fix); None: diffuse


def _code_rows(e: GnssEpoch, idx: np.ndarray, r: np.ndarray, rel_humidity: float):
    geom = pseudorange.geometry(e.sat_pos_ecef_m[idx], r, rel_humidity)
    pred = pseudorange.predict(geom, e.sat_clock_m[idx], 0.0, 0.0)
    J = pseudorange.jacobian(geom)[:, :4]  # position and clock
    return e.pseudorange_m[idx] - pred, J, geom


def _range_rows(ranges: Sequence[UwbRange], r: np.ndarray, bias: np.ndarray):
    a = np.array([u.anchor_pos_ecef_m for u in ranges]).reshape(-1, 3)
    d = r - a
    rho = np.linalg.norm(d, axis=1)
    z = np.array([u.range_m for u in ranges]) - bias
    J = np.column_stack((d / np.maximum(rho, uwb_range.MIN_RANGE_M)[:, None], np.zeros(len(a))))
    return z - rho, J


def _gauss_newton(e, idx, ranges, w_code, w_rng, bias, x0, rel_humidity):
    x = x0.copy()
    for _ in range(N_ITER):
        y_c, J_c, _ = _code_rows(e, idx, x[:3], rel_humidity)
        y_c = y_c - x[3]
        y_r, J_r = _range_rows(ranges, x[:3], bias)
        J = np.vstack((J_c * w_code[:, None], J_r * w_rng[:, None]))
        y = np.concatenate((y_c * w_code, y_r * w_rng))
        A = J.T @ J
        if not np.all(np.isfinite(A)) or np.linalg.cond(A) > COND_MAX:
            return None, math.inf
        dx = np.linalg.solve(A, J.T @ y)
        x += dx
        if np.linalg.norm(dx[:3]) < CONVERGED_M:
            y_c, _, _ = _code_rows(e, idx, x[:3], rel_humidity)
            y_r, _ = _range_rows(ranges, x[:3], bias)
            ssr = float(np.sum(((y_c - x[3]) * w_code) ** 2) + np.sum((y_r * w_rng) ** 2))
            return x, ssr
    return None, math.inf


def _weights(cfg, e: GnssEpoch, idx: np.ndarray, r: np.ndarray, ranges) -> tuple:
    g = cfg.gnss
    el = pseudorange.geometry(e.sat_pos_ecef_m[idx], r, cfg.rel_humidity).el_rad
    mp = g.mp_sigma_m * multipath_scale(g.mp_el_model, el)
    s_code = np.sqrt((g.code_sigma_m * cfg.code_sigma_scale) ** 2 + mp**2 + g.sisre_m**2)
    s_rng = []
    bias = []
    for u in ranges:
        b, b_var = uwb_range.bias(
            cfg.uwb, uwb_range.nlos_probability(cfg.uwb, u.rx_power_dbm, u.fp_power_dbm)
        )
        var = uwb_range.noise(cfg.uwb, u.range_sigma_m)
        var_a = uwb_range.anchor_var_enu(u.anchor_hacc_m, u.anchor_vacc_m)
        var_a = np.where(np.isfinite(var_a), var_a, 100.0)
        s_rng.append(math.sqrt(var + float(np.max(var_a)) + b_var))
        bias.append(b)
    return 1.0 / s_code, 1.0 / np.array(s_rng), np.array(bias)


def _usable(e: GnssEpoch) -> np.ndarray:
    ok = (
        np.isfinite(e.pseudorange_m)
        & np.all(np.isfinite(e.sat_pos_ecef_m), axis=1)
        & np.isfinite(e.sat_clock_m)
    )
    return np.flatnonzero(ok)


def initial_solution(
    cfg,
    e: GnssEpoch,
    ranges: Sequence[UwbRange] = (),
    prior: StandaloneFix | None = None,
) -> InitSolution | None:
    """The start-up solution of one epoch with the ranges of that epoch (module docstring);
    None when the rows cannot fix four unknowns."""
    sols = initial_solutions(cfg, e, ranges, prior)
    return sols[0] if sols else None


def initial_solutions(
    cfg,
    e: GnssEpoch,
    ranges: Sequence[UwbRange] = (),
    prior: StandaloneFix | None = None,
) -> list[InitSolution]:
    """Every distinct start-up solution, the preferred first (module docstring): more than
    one where the rows leave an ambiguity (three satellites and a range)."""
    idx = _usable(e)
    ranges = [
        u
        for u in ranges
        if math.isfinite(u.range_m)
        and u.range_m >= uwb_range.MIN_RANGE_M
        and np.all(np.isfinite(u.anchor_pos_ecef_m))
    ]
    if idx.size + len(ranges) < 4 or (idx.size < cfg.min_sats_init and not ranges):
        return []
    starts: list[np.ndarray] = []
    fix = prior if prior is not None and prior.fix_type >= 3 else None
    if fix is None and idx.size >= 4:
        fix = solve_spp(e)
    if fix is not None and fix.fix_type >= 3 and np.all(np.isfinite(fix.pos_ecef_m)):
        b0 = fix.clock_bias_m if math.isfinite(fix.clock_bias_m) else 0.0
        starts.append(np.append(fix.pos_ecef_m, b0))
    if ranges:
        starts += _anchor_starts(e, idx, ranges[0], cfg.rel_humidity)
    if not starts:
        return []
    w_code, w_rng, bias = _weights(cfg, e, idx, starts[0][:3], ranges)
    sols: list[tuple[np.ndarray, float]] = []
    for x0 in starts:
        x, ssr = _gauss_newton(e, idx, ranges, w_code, w_rng, bias, x0, cfg.rel_humidity)
        if x is not None and not any(
            np.linalg.norm(x[:3] - s[:3]) < SAME_SOLUTION_M for s, _ in sols
        ):
            sols.append((x, ssr))
    if ranges:
        _, _, h_a = ecef2lla(np.asarray(ranges[0].anchor_pos_ecef_m, float))
        sols = [(x, s) for x, s in sols if float(ecef2lla(x[:3])[2]) >= float(h_a) - BELOW_ANCHOR_M]
    if not sols and ranges and idx.size >= cfg.min_sats_init:
        # no solution the range agrees with: start from the satellites alone
        return initial_solutions(cfg, e, (), prior)
    # the best fits first; equally good ones (an exactly determined start has two): the
    # higher one first (the UAV flies above its UGV)
    best = min((s for _, s in sols), default=math.inf)
    tol = max(1e-6, 1e-3 * best)
    sols.sort(key=lambda xs: (xs[1] > best + tol, xs[1] if xs[1] > best + tol else 0.0,
                              -float(ecef2lla(xs[0][:3])[2])))  # fmt: skip
    good = [x for x, s in sols if s <= max(best + tol, chi2_4dof_ok(idx.size + len(ranges)))]
    return [_solution(cfg, e, idx, ranges, x, fix) for x in good]


def chi2_4dof_ok(n_rows: int) -> float:
    """A weighted sum of squared residuals still plausible for ``n_rows`` rows and four
    unknowns (the 99.9 % quantile of chi-square with n - 4 degrees of freedom, 0 when
    exactly determined)."""
    from scipy.stats import chi2

    return float(chi2.ppf(0.999, n_rows - 4)) if n_rows > 4 else 0.0


def _solution(cfg, e, idx, ranges, x, fix) -> InitSolution:
    _, _, geom = _code_rows(e, idx, x[:3], cfg.rel_humidity)
    keep = geom.el_rad >= cfg.el_mask_rad
    G = dop.geometry_matrix(geom.u_enu[keep])
    if ranges:
        u = np.array([x[:3] - np.asarray(r.anchor_pos_ecef_m, float) for r in ranges])
        u /= np.linalg.norm(u, axis=1)[:, None]
        G = np.vstack((G, dop.uwb_rows(u @ geom.R_enu2ecef, G.shape[1])))
    pd = dop.dops(G).pdop
    vel = np.full(3, np.nan)
    drift = math.nan
    if fix is not None and float(np.linalg.norm(np.asarray(fix.pos_ecef_m) - x[:3])) < 100.0:
        if np.all(np.isfinite(fix.vel_ecef_mps)):
            vel = np.asarray(fix.vel_ecef_mps, float).copy()
        drift = float(fix.clock_drift_mps)
    return InitSolution(
        x[:3].copy(), float(x[3]), vel, float(pd), drift, int(idx.size), len(ranges)
    )


def fix_solution(fix: StandaloneFix) -> InitSolution:
    """The start at the vehicle's own fix (module docstring): its position with the
    covariance of its ``hacc_m``/``vacc_m`` (:func:`~coopnav_mav.core.models.uwb_range.
    anchor_var_enu`, the reading of every reported accuracy) about the local vertical, its
    velocity (NaN: unknown) and clock."""
    pos = np.asarray(fix.pos_ecef_m, dtype=float).copy()
    lat, lon, _ = ecef2lla(pos)
    R = R_enu2ecef(float(lat), float(lon))
    cov = R @ np.diag(uwb_range.anchor_var_enu(fix.hacc_m, fix.vacc_m)) @ R.T
    vel = np.asarray(fix.vel_ecef_mps, dtype=float).copy()
    bias = float(fix.clock_bias_m) if math.isfinite(fix.clock_bias_m) else 0.0
    return InitSolution(pos, bias, vel, float(fix.pdop), float(fix.clock_drift_mps),
                        max(int(fix.num_sats), 0), 0, cov)  # fmt: skip


def _anchor_starts(e: GnssEpoch, idx: np.ndarray, u: UwbRange, rel_humidity: float):
    """Points on the range's sphere above the anchor, each with the clock that best fits
    the satellites from there (the iteration then finds the nearby solution)."""
    a = np.asarray(u.anchor_pos_ecef_m, dtype=float)
    lat, lon, _ = ecef2lla(a)
    R = R_enu2ecef(float(lat), float(lon))
    out = []
    for el in np.radians(START_ELEVATIONS_DEG):
        for az in np.linspace(0.0, 2 * math.pi, START_AZIMUTHS, endpoint=False):
            d = np.array([math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)])
            r = a + R @ d * max(u.range_m, 1.0)
            y, _, _ = _code_rows(e, idx, r, rel_humidity)
            out.append(np.append(r, float(np.median(y)) if y.size else 0.0))
    return out


@dataclass(frozen=True, slots=True, eq=False)
class InitAttitude:
    q_b2e_wxyz: np.ndarray
    tilt_sigma_rad: float
    heading_sigma_rad: float
    heading_guessed: bool
    source: str  # "attitude" | "levelling+velocity" | "levelling"


def initial_attitude(
    cfg,
    pos_ecef_m: np.ndarray,
    vel_ecef_mps: np.ndarray,
    mean_f_b_mps2: np.ndarray | None,
    report: AttitudeReport | None,
) -> InitAttitude:
    """The starting attitude and its uncertainty (module docstring)."""
    lat, lon, _ = (float(v) for v in ecef2lla(pos_ecef_m))
    if report is not None:
        q = ins.q_b2e_from_euler(report.roll_rad, report.pitch_rad, report.yaw_rad, lat, lon)
        return InitAttitude(q, report.tilt_sigma_rad, report.heading_sigma_rad, False, "attitude")
    tilt = cfg.init_tilt_sigma_rad
    if mean_f_b_mps2 is None:
        f = np.array([0.0, 0.0, -G0_MPS2])
        tilt = math.radians(10.0)
    else:
        f = np.asarray(mean_f_b_mps2, float)
    v = np.asarray(vel_ecef_mps, float)
    v_enu = v @ R_enu2ecef(lat, lon) if np.all(np.isfinite(v)) else np.zeros(3)
    speed = float(np.hypot(v_enu[0], v_enu[1]))
    if speed > cfg.heading_from_velocity_mps:
        yaw = math.atan2(v_enu[0], v_enu[1])
        q = ins.level_attitude(f, yaw, lat, lon)
        return InitAttitude(q, tilt, math.radians(20.0), True, "levelling+velocity")
    q = ins.level_attitude(f, 0.0, lat, lon)
    return InitAttitude(q, tilt, cfg.init_heading_unknown_sigma_rad, True, "levelling")


def initial_covariance(cfg, sol: InitSolution, att: InitAttitude) -> np.ndarray:
    """``P0`` (18, 18) of the core error state (module docstring)."""
    lat, lon, _ = (float(v) for v in ecef2lla(sol.pos_ecef_m))
    imu, g = cfg.imu, cfg.gnss
    var_ba = (
        imu.accel_bias_const_sigma_mps2**2
        + imu.accel_bias_instab_sigma_mps2**2
        + (G0_MPS2 * imu.accel_scale_sigma) ** 2
    )
    var_bg = imu.gyro_bias_const_sigma_rps**2 + imu.gyro_bias_instab_sigma_rps**2
    P0 = np.zeros((N_CORE, N_CORE))
    Rn = R_ned2ecef(lat, lon)
    t, h = att.tilt_sigma_rad, att.heading_sigma_rad
    P0[ATT, ATT] = Rn @ np.diag([t * t, t * t, h * h]) @ Rn.T
    vel_known = bool(np.all(np.isfinite(sol.vel_ecef_mps)))
    vs = cfg.init_vel_sigma_mps if vel_known else cfg.init_vel_sigma_unknown_mps
    P0[VEL, VEL] = accel_shape(cfg, sol.pos_ecef_m) * vs**2
    if sol.pos_cov_ecef_m2 is None:
        pdop = sol.pdop if math.isfinite(sol.pdop) else 100.0
        s_pos = max(cfg.init_pos_sigma_m, 5.0 * pdop * g.ure_m)
        P0[POS, POS] = np.eye(3) * s_pos**2
    else:  # a given start (fix_solution): its own accuracy; the clock, unknown indoors
        P0[POS, POS] = sol.pos_cov_ecef_m2
        s_pos = cfg.init_clock_sigma_m
    if cfg.motion == "ins":
        P0[BA, BA] = np.eye(3) * max(var_ba, 1e-12)
        P0[BG, BG] = np.eye(3) * max(var_bg, 1e-16)
    else:  # no IMU: attitude and biases are not states of the model
        P0[ATT, ATT] = 0.0
    P0[CLK, CLK] = max(cfg.init_clock_sigma_m, s_pos) ** 2
    drift_known = math.isfinite(sol.clock_drift_mps)
    P0[DRIFT, DRIFT] = (
        DRIFT_FROM_DOPPLER_SIGMA_MPS if drift_known else cfg.clock.init_drift_sigma_mps
    ) ** 2
    P0[TROPO, TROPO] = cfg.tropo_sigma_m**2
    return P0


HOLD_RANGE_S = 0.5
"""A range this close in time to the held start-up epoch starts the filter with it."""


class StartUp:
    """What the filter starts from, gathered until it starts (module docstring)."""

    def __init__(self, cfg) -> None:
        self.cfg = cfg
        self.f_sum = [0.0, 0.0, 0.0]  # the specific force summed since power-up (levelling)
        self.n_imu = 0
        self.t_imu: float | None = None
        self.fix: StandaloneFix | None = None  # the UAV's last 3-D fix
        self.att_report: AttitudeReport | None = None
        self.epoch: GnssEpoch | None = None  # held with its instant's ranges
        self.ranges: list[UwbRange] = []
        self.attitude: InitAttitude | None = None  # what the filter started with

    def on_imu(self, s) -> None:
        self.f_sum = [a + b for a, b in zip(self.f_sum, s.f_b_mps2.tolist(), strict=True)]
        self.n_imu += 1
        self.t_imu = s.t_gps_s

    def on_fix(self, fix: StandaloneFix) -> bool:
        """Keep a 3-D fix; True when the filter starts from it (no GNSS receiver)."""
        if fix.fix_type < 3:
            return False
        self.fix = fix
        return not self.cfg.use_gnss

    def hold(self, e: GnssEpoch) -> None:
        """The UAV's epoch, held until its instant's ranges are in."""
        self.epoch, self.ranges = e, []

    def on_range(self, u: UwbRange) -> None:
        if self.epoch is not None and abs(u.t_gps_s - self.epoch.t_gps_s) < HOLD_RANGE_S:
            self.ranges.append(u)

    def due(self, t_gps_s: float, before: bool = True) -> bool:
        """The held epoch has all its instant's events: an event of a later instant
        (``before``), or the instant's end."""
        e = self.epoch
        if e is None:
            return False
        return t_gps_s > e.t_gps_s + 1e-9 if before else t_gps_s >= e.t_gps_s - 1e-9

    def take(self) -> tuple[float, list[InitSolution], list]:
        """The held epoch's start: ``(t_gps_s, roots, events to fuse)``; nothing held after."""
        e, ranges = self.epoch, self.ranges
        self.epoch, self.ranges = None, []
        return e.t_gps_s, initial_solutions(self.cfg, e, ranges, self.fix), [e, *ranges]

    def attitude_at(self, sol: InitSolution) -> InitAttitude:
        """The start-up attitude at root ``sol`` (:func:`initial_attitude`)."""
        mean_f = np.array(self.f_sum) / self.n_imu if self.n_imu else None
        return initial_attitude(self.cfg, sol.pos_ecef_m, sol.vel_ecef_mps, mean_f, self.att_report)
