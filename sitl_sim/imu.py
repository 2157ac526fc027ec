"""Strapdown IMU simulation: exact specific force and angular rate from the truth, plus errors.

Ideal outputs (Groves 2013 eqs 5.36 and 2.x, ECEF frame ``e``, body FRD ``b``)::

    f_ib^b  = C_e^b ( a_eb^e - g^e(r) + 2 Omega_ie^e v_eb^e )
    w_ib^b  = w_eb^b + C_e^b w_ie^e,         w_ie^e = [0, 0, OMEGA_E]

with ``g`` the J2 gravity of :mod:`coopnav_mav.core.gravity` (gravitational + centrifugal:
the centrifugal term ``-Omega Omega r`` is inside ``g``, not added again).  A sample stamped
``t`` is the *mean* over ``[t - dt, t]`` (the contract of ``ImuSample``), computed with
2-point Gauss-Legendre quadrature of the analytic truth: exact for cubic signals; the
remainder ``dt^4 f^(4) / 4320`` is ~1e-15 of the signal for these smooth trajectories at
100 Hz (a third node would cost 50 % more time for nothing measurable).

Errors per axis (``ImuSpec``)::

    measured = (1 + s) * ideal + b_const + b_gm(t) + n
    s ~ N(0, scale_sigma^2), b_const ~ N(0, bias_const_sigma^2)  (drawn at turn-on)
    b_gm: first-order Gauss-Markov (bias instability sigma, tau) sampled at t
    n ~ N(0, rw^2 / dt)   (the mean of white noise of root PSD rw over dt: VRW / ARW)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.frames import OMEGA_E_RPS, LocalFrame
from coopnav_mav.core.gravity import gravity_ecef
from coopnav_mav.core.sensor_specs import ImuSpec
from sitl_sim.errors import IMU_SUB, GaussMarkov, stream
from sitl_sim.trajectory import Trajectory, truth_ecef

_GL_X = np.array([-1.0, 1.0]) / np.sqrt(3.0)
_GL_W = np.array([0.5, 0.5])  # weights for the mean over the interval
_W_IE = np.array([0.0, 0.0, OMEGA_E_RPS])


def ideal_imu(traj: Trajectory, frame: LocalFrame, t_rel_s) -> tuple[np.ndarray, np.ndarray]:
    """Instantaneous ``(f_ib^b, w_ib^b)`` (N, 3) at times ``t_rel_s`` (module docstring)."""
    tr = truth_ecef(traj, frame, t_rel_s)
    C_eb = np.transpose(tr.C_b2e, (0, 2, 1))
    cor = 2.0 * np.cross(_W_IE, tr.vel_ecef_mps)
    f_e = tr.acc_ecef_mps2 - gravity_ecef(tr.pos_ecef_m) + cor
    f_b = np.einsum("nij,nj->ni", C_eb, f_e)
    w_b = tr.w_eb_b_rps + C_eb @ _W_IE
    return f_b, w_b


def mean_imu(traj: Trajectory, frame: LocalFrame, t_end_rel_s, dt_s: float):
    """Mean ``(f, w)`` over ``[t - dt, t]`` for each ``t`` in ``t_end_rel_s`` (N,)."""
    t = np.asarray(t_end_rel_s, dtype=float)
    nodes = (t[:, None] - 0.5 * dt_s + 0.5 * dt_s * _GL_X).ravel()
    f, w = ideal_imu(traj, frame, nodes)
    k = len(_GL_X)
    f = np.einsum("nkj,k->nj", f.reshape(len(t), k, 3), _GL_W)
    w = np.einsum("nkj,k->nj", w.reshape(len(t), k, 3), _GL_W)
    return f, w


@dataclass(frozen=True, slots=True, eq=False)
class ImuChunk:
    """A block of consecutive samples with their error terms (for data sets and tests)."""

    t_rel_s: np.ndarray  # (K,) sample stamps (end of each averaging interval)
    f_b_mps2: np.ndarray  # (K, 3) measured
    w_ib_b_rps: np.ndarray
    f_true_mps2: np.ndarray  # (K, 3) ideal means
    w_true_rps: np.ndarray
    accel_bias_mps2: np.ndarray  # (K, 3) b_const + b_gm
    gyro_bias_rps: np.ndarray


class ImuModel:
    """A seeded IMU: turn-on biases and scale factors, bias-instability state, white noise.

    ``chunk(traj, frame, t_end_rel_s)`` must be called with consecutive blocks of sample
    times; the noise streams are drawn block by block (3 normals per axis set per sample),
    so any blocking of the same times gives the same samples."""

    def __init__(self, spec: ImuSpec, dt_s: float, seed: int):
        self.spec = spec
        self.dt_s = float(dt_s)
        init = stream(seed, "imu", IMU_SUB["init"])
        z = init.standard_normal((4, 3))
        self.accel_bias_const = spec.accel_bias_const_sigma_mps2 * z[0]
        self.gyro_bias_const = spec.gyro_bias_const_sigma_rps * z[1]
        self.accel_scale = spec.accel_scale_sigma * z[2]
        self.gyro_scale = spec.gyro_scale_sigma * z[3]
        self._rng = {k: stream(seed, "imu", v) for k, v in IMU_SUB.items() if k != "init"}
        self._gm_a = GaussMarkov(spec.accel_bias_instab_sigma_mps2, spec.accel_bias_tau_s, dt_s)
        self._gm_g = GaussMarkov(spec.gyro_bias_instab_sigma_rps, spec.gyro_bias_tau_s, dt_s)
        self._x_a: np.ndarray | None = None  # last GM state (None before the first sample)
        self._x_g: np.ndarray | None = None

    def chunk(self, traj: Trajectory, frame: LocalFrame, t_end_rel_s) -> ImuChunk:
        t = np.asarray(t_end_rel_s, dtype=float)
        n = len(t)
        f_true, w_true = mean_imu(traj, frame, t, self.dt_s)
        r = self._rng
        wa = r["accel_white"].standard_normal((n, 3))
        wg = r["gyro_white"].standard_normal((n, 3))
        ga = self._gm_a.sequence(r["accel_gm"].standard_normal((n, 3)), self._x_a)
        gg = self._gm_g.sequence(r["gyro_gm"].standard_normal((n, 3)), self._x_g)
        if n:
            self._x_a, self._x_g = ga[-1], gg[-1]
        sp = self.spec
        ba = self.accel_bias_const + ga
        bg = self.gyro_bias_const + gg
        f = (1.0 + self.accel_scale) * f_true + ba + sp.accel_vrw_mps_rthz / np.sqrt(self.dt_s) * wa
        w = (1.0 + self.gyro_scale) * w_true + bg + sp.gyro_arw_rps_rthz / np.sqrt(self.dt_s) * wg
        return ImuChunk(t, f, w, f_true, w_true, ba, bg)
