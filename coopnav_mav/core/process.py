"""Process model of the error state: ``F`` and ``Q`` (continuous and discrete).

Core error state (18, the paper's Eq. 7), ECEF, errors defined as truth minus estimate::

    0:3   dpsi   attitude error, C_true = exp([dpsi x]) C_est            rad
    3:6   dv     velocity error                                          m/s
    6:9   dr     position error                                          m
    9:12  dba    accelerometer bias error (measured = true + bias)       m/s^2
    12:15 dbg    gyro bias error                                         rad/s
    15    dcb    receiver clock bias (c * dt_rx)                         m
    16    dcd    receiver clock drift                                    m/s
    17    dTz    zenith troposphere delay correction to the model        m

Dynamics (Groves 2013 eq. 14.48-14.50, ECEF; ``f_e = C f_b`` the specific force in ECEF,
``G = dg/dr``)::

    dpsi' = -Omega_ie dpsi - C dbg - C w_g
    dv'   = -[f_e x] dpsi - 2 Omega_ie dv + G dr - C dba - C w_a
    dr'   = dv
    dba'  = w_ba,  dbg' = w_bg                  random walk (the paper's model)
    dcb'  = dcd + w_cb,  dcd' = w_cd            two-state clock (Groves 9.4.2.2)
    dTz'  = w_T                                 random walk

Noise PSDs from :class:`~coopnav_mav.core.sensor_specs.ImuSpec`: ``w_g`` angle random walk
squared, ``w_a`` velocity random walk squared (isotropic, so ``C Q C^T = Q``), bias random
walks ``2 sigma^2 / tau`` of the bias-instability Gauss-Markov process (its PSD at low
frequency: a random walk with that PSD bounds the GM's variance growth and exceeds it after
``tau``, so the model is never over-confident about the biases).

Discretisation over a step ``dt`` with ``F`` held constant: ``Phi = I + F dt + (F dt)^2/2``
and trapezoidal ``Q_d = (Phi Q_c Phi^T + Q_c) dt / 2`` (Groves 3.2.4; exact to 2nd order,
which at 10 Hz leaves terms ~1e-4 of the noise itself).  The clock block uses filterpy's
``Q_continuous_white_noise`` (the exact integral for the drift's white-noise input), plus
the bias's own white-noise PSD.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.common import Q_continuous_white_noise

from coopnav_mav.core.frames import OMEGA_E_RPS
from coopnav_mav.core.sensor_specs import ClockSpec, ImuSpec

N_CORE = 18
ATT = slice(0, 3)
VEL = slice(3, 6)
POS = slice(6, 9)
BA = slice(9, 12)
BG = slice(12, 15)
CLK = 15
DRIFT = 16
TROPO = 17

_OMEGA = np.array([[0.0, -OMEGA_E_RPS, 0.0], [OMEGA_E_RPS, 0.0, 0.0], [0.0, 0.0, 0.0]])


def bias_rw_psd(sigma: float, tau_s: float) -> float:
    """PSD of the random walk standing in for a GM bias of ``sigma``, ``tau_s``."""
    return 0.0 if sigma <= 0.0 or not math.isfinite(tau_s) else 2.0 * sigma * sigma / tau_s


def gm_decay(tau_s: float, dt: float) -> float:
    """First-order Gauss-Markov transition ``exp(-dt/tau)`` (1 for a constant)."""
    return 1.0 if not math.isfinite(tau_s) or tau_s <= 0.0 else math.exp(-dt / tau_s)


def gm_q(sigma: float, tau_s: float, dt: float) -> float:
    """Discrete GM process noise ``sigma^2 (1 - exp(-2 dt/tau))`` (0 for a constant)."""
    if not math.isfinite(tau_s) or tau_s <= 0.0:
        return 0.0
    return sigma * sigma * -math.expm1(-2.0 * dt / tau_s)


def core_F(C_b2e: np.ndarray, f_e_mps2: np.ndarray, G: np.ndarray, out=None) -> np.ndarray:
    """Continuous-time ``F`` (18x18) of the core error state (module docstring)."""
    F = np.zeros((N_CORE, N_CORE)) if out is None else out
    F[ATT, ATT] = -_OMEGA
    F[VEL, VEL] = -2.0 * _OMEGA
    F[POS, VEL] = np.eye(3)
    F[CLK, DRIFT] = 1.0
    return _set_varying(F, C_b2e, f_e_mps2, G)


def _set_varying(F: np.ndarray, C_b2e: np.ndarray, f_e_mps2, G: np.ndarray) -> np.ndarray:
    """The blocks of :func:`core_F` that move with the attitude, the specific force and the
    position; the others are constants (a sub-step writes only these into its ``F``)."""
    np.negative(C_b2e, out=F[ATT, BG])
    F[VEL, BA] = F[ATT, BG]
    fx, fy, fz = f_e_mps2
    F[VEL, ATT] = [[0.0, fz, -fy], [-fz, 0.0, fx], [fy, -fx, 0.0]]  # -[f x]
    F[VEL, POS] = G
    return F


def core_Qc(imu: ImuSpec, clock: ClockSpec, tropo_q_m2ps: float) -> np.ndarray:
    """Continuous-time noise PSD (diagonal, 18x18; the clock drift enters via filterpy)."""
    q = np.zeros(N_CORE)
    q[ATT] = imu.gyro_arw_rps_rthz**2
    q[VEL] = imu.accel_vrw_mps_rthz**2
    q[BA] = bias_rw_psd(imu.accel_bias_instab_sigma_mps2, imu.accel_bias_tau_s)
    q[BG] = bias_rw_psd(imu.gyro_bias_instab_sigma_rps, imu.gyro_bias_tau_s)
    q[TROPO] = tropo_q_m2ps
    return np.diag(q)


_CLOCK_Q_CACHE: dict[tuple[float, float, float], np.ndarray] = {}


def clock_Qd(clock: ClockSpec, dt: float) -> np.ndarray:
    """Discrete 2x2 clock noise: filterpy's white-noise-acceleration block for the drift
    PSD plus ``q_bias dt`` on the bias.  Cached per (spec, dt): sub-steps repeat the same
    ``dt`` and filterpy's helper costs more than the rest of a sub-step."""
    key = (clock.q_bias_m2ps, clock.q_drift_m2ps3, round(dt, 9))
    Q = _CLOCK_Q_CACHE.get(key)
    if Q is None:
        Q = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=clock.q_drift_m2ps3)
        Q[0, 0] += clock.q_bias_m2ps * dt
        if len(_CLOCK_Q_CACHE) < 256:
            _CLOCK_Q_CACHE[key] = Q
    return Q.copy()


def discretize(F: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Q_d)``: 2nd-order transition and trapezoidal noise (module docstring)."""
    Fdt = F * dt
    Phi = Fdt @ Fdt
    Phi *= 0.5
    Phi += Fdt
    Phi.flat[:: Phi.shape[0] + 1] += 1.0  # the diagonal
    Qd = Phi @ Qc @ Phi.T
    Qd += Qc
    Qd *= 0.5 * dt
    return Phi, Qd


class CoreAccumulator:
    """Accumulates the core transition and noise between covariance updates.

    Sub-steps are taken at ``COV_STEP_S``-ish intervals (whenever the INS has run that long)
    with ``F`` frozen at the sub-step's mean specific force; their product
    ``Phi = Phi_k ... Phi_1`` and ``Q = Phi_k Q Phi_k^T + Q_k`` are applied to the full
    covariance only when a measurement needs it.  The clock block is exact (its ``F`` is
    constant) and is put in by :meth:`substep` too, the full 18x18 staying one product.
    """

    __slots__ = ("Phi", "Q", "dt", "Qc", "clock", "_F", "n_sub", "extra_q", "_clock_q")

    def __init__(self, imu: ImuSpec, clock: ClockSpec, tropo_q_m2ps: float) -> None:
        self.Qc = core_Qc(imu, clock, tropo_q_m2ps)
        self.clock = clock
        self._F = core_F(np.eye(3), np.zeros(3), np.zeros((3, 3)))  # constants set once
        self._clock_q: tuple[float, np.ndarray] = (math.nan, np.zeros((2, 2)))
        self.reset()

    def reset(self) -> None:
        self.Phi = np.eye(N_CORE)
        self.Q = np.zeros((N_CORE, N_CORE))
        self.dt = 0.0
        self.n_sub = 0

    def substep(
        self, C_b2e: np.ndarray, f_e_mps2: np.ndarray, G: np.ndarray, dt: float, q_extra=None
    ) -> None:
        """Fold one sub-step of length ``dt`` into the accumulated ``Phi``/``Q``.

        ``q_extra`` (18,) is extra discrete variance added on the diagonal at the step's
        end (the scale-factor allowance on the biases)."""
        if dt <= 0.0:
            return
        F = _set_varying(self._F, C_b2e, f_e_mps2, G)
        Phi, Qd = discretize(F, self.Qc, dt)
        if self._clock_q[0] != dt:  # sub-steps repeat the same dt
            self._clock_q = (dt, clock_Qd(self.clock, dt))
        Qd[CLK : DRIFT + 1, CLK : DRIFT + 1] += self._clock_q[1]
        if q_extra is not None:
            Qd.flat[:: N_CORE + 1] += q_extra  # the diagonal
        self.Phi = Phi @ self.Phi
        Q = Phi @ self.Q @ Phi.T
        Q += Qd
        self.Q = Q
        self.dt += dt
        self.n_sub += 1
