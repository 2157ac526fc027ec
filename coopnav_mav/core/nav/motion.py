"""The nominal trajectory and the core (18-state) covariance transition between measurements.

Two motion models with one face, so that the fusion steps do not care which one runs:

* :class:`InsMotion` -- the strapdown INS (:class:`~coopnav_mav.core.ins.Strapdown`) fed at
  the IMU rate; the core transition and noise of :mod:`~coopnav_mav.core.process` are
  accumulated at ``cov_step_s`` sub-steps (10 Hz) with ``F`` frozen at each sub-step's mean
  specific force, and handed over when a measurement needs them.
* :class:`PvMotion` -- no IMU (real RINEX observations, ``coopnav solve``; the indoor UWB
  set): position and velocity with white acceleration of PSD ``q A`` (the constant-velocity
  model, filterpy's ``Q_continuous_white_noise`` on each axis of ``A``), the same 18-state
  layout with the attitude and IMU-bias blocks inert (zero variance, no coupling), so that
  every measurement model and fusion step is shared.  ``A`` (:func:`accel_shape`) is the
  identity, or for a vehicle held to the local level plane ``I - (1 - s) up up^T``
  (``s`` = ``NavConfig.pv_vertical_scale``).

Both: ``advance(t)`` brings the nominal to a measurement time, ``take_transition()`` returns
``(Phi, Q, dt)`` since the last call, ``peek_transition()`` the same without consuming it
(snapshots must not change a run), ``correct(dx)`` applies the closed-loop feedback,
``pos_at(t)`` extrapolates the position to a time just after the last IMU sample.
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_continuous_white_noise

from coopnav_mav.core import ins, process
from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.process import ATT, BA, BG, CLK, DRIFT, N_CORE, POS, VEL
from coopnav_mav.core.types import ImuSample


class InsMotion:
    """Strapdown INS plus the sub-stepped core covariance transition (module docstring)."""

    is_inertial = True

    def __init__(self, cfg, t_gps_s: float, pos_ecef_m, vel_ecef_mps, q_b2e_wxyz) -> None:
        self.cfg = cfg
        self.ins = ins.Strapdown(t_gps_s, pos_ecef_m, vel_ecef_mps, q_b2e_wxyz)
        self._acc = process.CoreAccumulator(cfg.imu, cfg.clock, cfg.tropo_q_m2ps)
        sa = cfg.imu.accel_scale_sigma if cfg.scale_factor_noise else 0.0
        sg = cfg.imu.gyro_scale_sigma if cfg.scale_factor_noise else 0.0
        self._scale_a, self._scale_g = sa, sg
        self._q_extra = np.zeros(N_CORE)
        self._f_ref: list[float] | None = None
        self._w_ref: list[float] | None = None
        self._C_prev: np.ndarray | None = None

    # --- the nominal ---------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.ins.t

    def pos(self) -> np.ndarray:
        return self.ins.pos()

    def vel(self) -> np.ndarray:
        return self.ins.vel()

    def quat(self) -> np.ndarray:
        return self.ins.quat()

    @property
    def accel_bias_mps2(self) -> np.ndarray:
        return np.array(self.ins.ba)

    @property
    def gyro_bias_rps(self) -> np.ndarray:
        return np.array(self.ins.bg)

    def pos_at(self, t_gps_s: float) -> np.ndarray:
        """The position at ``t_gps_s`` (at most one IMU interval after the last sample)."""
        return np.array(self.ins.r) + np.array(self.ins.v) * (t_gps_s - self.ins.t)

    def imu(self, s: ImuSample) -> bool:
        """Mechanise one sample (False for a stale one); fold a covariance sub-step when due."""
        ins_ = self.ins
        dt = s.t_gps_s - ins_.t
        if dt <= 0.0:
            return False
        f = s.f_b_mps2.tolist()
        w = s.w_ib_b_rps.tolist()
        ins_.step(s.t_gps_s, dt, f[0], f[1], f[2], w[0], w[1], w[2])
        if ins_.acc_dt >= self.cfg.cov_step_s:
            self._substep(f, w)
        return True

    def _substep(self, f: list[float] | None = None, w: list[float] | None = None) -> None:
        ins_ = self.ins
        dv, dt = ins_.take_increments()
        if dt <= 0.0:
            return
        q_extra = None
        if f is not None and (self._scale_a > 0 or self._scale_g > 0):
            # a scale-factor error s*x seen by a bias state: its change s*dx over the step
            fr, wr = self._f_ref, self._w_ref
            if fr is not None:
                q = self._q_extra
                sa, sg = self._scale_a, self._scale_g
                for i in range(3):
                    q[BA.start + i] = (sa * (f[i] - fr[i])) ** 2
                    q[BG.start + i] = (sg * (w[i] - wr[i])) ** 2
                q_extra = q
            self._f_ref, self._w_ref = f, w
        G = np.array(ins_._G).reshape(3, 3)
        C_now = ins_.dcm()
        # F's C at mid-sub-step: the body turns ~0.03 rad in 0.1 s of a turn
        C = C_now if self._C_prev is None else 0.5 * (self._C_prev + C_now)
        self._C_prev = C_now
        self._acc.substep(C, dv / dt, G, dt, q_extra)

    # --- the covariance transition -------------------------------------------------------
    def advance(self, t_gps_s: float) -> None:
        """The INS is advanced by the IMU; measurements use :meth:`pos_at`."""

    def take_transition(self) -> tuple[np.ndarray, np.ndarray, float]:
        if self.ins.acc_dt > 0.0:
            self._substep()
        acc = self._acc
        out = (acc.Phi, acc.Q, acc.dt)
        acc.reset()
        return out

    def peek_transition(self) -> tuple[np.ndarray, np.ndarray, float]:
        acc = self._acc
        return acc.Phi, acc.Q, acc.dt

    @property
    def pending_dt(self) -> float:
        """Time not yet handed over (sub-steps folded plus the unfolded INS remainder)."""
        return self._acc.dt + self.ins.acc_dt

    def correct(self, dx: np.ndarray) -> None:
        self.ins.correct(dx[ATT], dx[VEL], dx[POS], dx[BA], dx[BG])

    def reflect(self, pos_ecef_m: np.ndarray, R: np.ndarray) -> None:
        """Move the nominal to its mirror image (a mirror hypothesis): the position to
        ``pos_ecef_m``, the velocity through the reflection ``R``."""
        self.ins.r = [float(v) for v in pos_ecef_m]
        self.ins.v = [float(v) for v in R @ np.array(self.ins.v)]
        self.ins.refresh_gravity()


class PvMotion:
    """Position/velocity random walk without an IMU (module docstring)."""

    is_inertial = False

    def __init__(self, cfg, t_gps_s: float, pos_ecef_m, vel_ecef_mps) -> None:
        self.cfg = cfg
        self.shape = accel_shape(cfg, pos_ecef_m)  # the PSD's axes, fixed at the start
        self.t = float(t_gps_s)
        self.r = np.asarray(pos_ecef_m, dtype=float).copy()
        self.v = np.asarray(vel_ecef_mps, dtype=float).copy()
        self._Phi = np.eye(N_CORE)
        self._Q = np.zeros((N_CORE, N_CORE))
        self._dt = 0.0

    def pos(self) -> np.ndarray:
        return self.r.copy()

    def vel(self) -> np.ndarray:
        return self.v.copy()

    def quat(self) -> np.ndarray:
        return np.full(4, np.nan)

    @property
    def accel_bias_mps2(self) -> np.ndarray:
        return np.full(3, np.nan)

    @property
    def gyro_bias_rps(self) -> np.ndarray:
        return np.full(3, np.nan)

    def pos_at(self, t_gps_s: float) -> np.ndarray:
        return self.r + self.v * (t_gps_s - self.t)

    def imu(self, s: ImuSample) -> bool:
        return False  # no IMU in this model

    def advance(self, t_gps_s: float) -> None:
        """Move the nominal to ``t_gps_s`` and fold the transition of the interval."""
        dt = float(t_gps_s) - self.t
        if dt <= 0.0:
            return
        self.r = self.r + self.v * dt
        self.t = float(t_gps_s)
        Phi, Q = pv_transition(dt, self.cfg.pv_accel_psd_m2ps3, self.cfg, self.shape)
        self._Phi = Phi @ self._Phi
        self._Q = Phi @ self._Q @ Phi.T + Q
        self._dt += dt

    def take_transition(self) -> tuple[np.ndarray, np.ndarray, float]:
        out = (self._Phi, self._Q, self._dt)
        self._Phi, self._Q, self._dt = np.eye(N_CORE), np.zeros((N_CORE, N_CORE)), 0.0
        return out

    def peek_transition(self) -> tuple[np.ndarray, np.ndarray, float]:
        return self._Phi, self._Q, self._dt

    @property
    def pending_dt(self) -> float:
        return self._dt

    def correct(self, dx: np.ndarray) -> None:
        self.r = self.r + dx[POS]
        self.v = self.v + dx[VEL]

    def reflect(self, pos_ecef_m: np.ndarray, R: np.ndarray) -> None:
        self.r = np.asarray(pos_ecef_m, dtype=float).copy()
        self.v = R @ self.v


def accel_shape(cfg, pos_ecef_m) -> np.ndarray:
    """``A`` (3, 3, ECEF) of the PV model's acceleration PSD ``q A``: the identity, or with
    ``cfg.pv_vertical_scale`` ``s < 1`` (a vehicle on a floor) ``I - (1 - s) up up^T``,
    ``up`` the local vertical at ``pos_ecef_m`` (a room's extent does not turn it)."""
    s = float(cfg.pv_vertical_scale)
    if cfg.motion != "pv" or s == 1.0:
        return np.eye(3)
    lat, lon, _ = ecef2lla(np.asarray(pos_ecef_m, dtype=float))
    up = R_enu2ecef(float(lat), float(lon))[:, 2]
    return np.eye(3) - (1.0 - s) * np.outer(up, up)


def pv_transition(
    dt: float, q_accel: float, cfg, shape: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Q)`` of the PV model over ``dt`` on the 18-state layout: ``r' = v``,
    ``v' = w`` (PSD ``q_accel shape``, :func:`accel_shape`), the clock's two-state walk and
    the troposphere's random walk as in the INS model; attitude and bias blocks stay
    inert."""
    Phi = np.eye(N_CORE)
    Phi[POS, VEL] = np.eye(3) * dt
    Phi[CLK, DRIFT] = dt
    Q = np.zeros((N_CORE, N_CORE))
    q2 = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=q_accel)
    Q[POS, POS], Q[POS, VEL] = q2[0, 0] * shape, q2[0, 1] * shape
    Q[VEL, POS], Q[VEL, VEL] = q2[1, 0] * shape, q2[1, 1] * shape
    Q[CLK : DRIFT + 1, CLK : DRIFT + 1] = process.clock_Qd(cfg.clock, dt)
    Q[process.TROPO, process.TROPO] = cfg.tropo_q_m2ps * dt
    return Phi, Q
