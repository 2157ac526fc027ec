"""GLONASS broadcast ephemeris: numerical integration of the PZ-90 state vector.

Model (GLONASS ICD 2008, A.3.1.2), in the rotating PZ-90 frame, ``r = |p|``:

    dv_x/dt = -mu x / r^3 - 3/2 J2 mu ae^2 x / r^5 (1 - 5 z^2 / r^2) + w^2 x + 2 w v_y + a_x
    dv_y/dt = -mu y / r^3 - 3/2 J2 mu ae^2 y / r^5 (1 - 5 z^2 / r^2) + w^2 y - 2 w v_x + a_y
    dv_z/dt = -mu z / r^3 - 3/2 J2 mu ae^2 z / r^5 (3 - 5 z^2 / r^2)                + a_z

with ``mu = 398600.4418 km^3/s^2``, ``ae = 6378136 m``, ``J2 = 1082625.75e-9``,
``w = 7.292115e-5 rad/s`` and the lunisolar accelerations ``a`` from the record held
constant.  Integrated by classical RK4 from ``tb`` with equal steps of at most 60 s.

Clock: ``dt_sv = -TauN + GammaN (t - tb)`` (RINEX stores ``-TauN`` and ``+GammaN``).  The
broadcast position is the centre of mass (unlike GPS/Galileo/BeiDou's antenna phase centre).
PZ-90.11 is used as if it were ITRF (differences of a few centimetres).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

MU_PZ90_M3PS2 = 398600.4418e9
AE_PZ90_M = 6378136.0
J2_PZ90 = 1082625.75e-9
OMEGA_PZ90_RPS = 7.292115e-5
MAX_STEP_S = 60.0


@dataclass(frozen=True, slots=True, eq=False)
class GlonassRecords:
    """GLONASS ephemeris records (struct of arrays).  ``tb_gps_s`` is the reference time
    converted from Moscow time (UTC + 3 h) to GPS seconds."""

    sat_ids: tuple[str, ...]
    tb_gps_s: np.ndarray
    pos_m: np.ndarray  # (N, 3) PZ-90 ECEF at tb
    vel_mps: np.ndarray  # (N, 3)
    acc_mps2: np.ndarray  # (N, 3) lunisolar acceleration
    clk_bias_s: np.ndarray  # -TauN
    clk_rel_freq: np.ndarray  # +GammaN
    health: np.ndarray
    freq_channel: np.ndarray
    half_window_s: np.ndarray
    preference: np.ndarray

    def __len__(self) -> int:
        return len(self.sat_ids)

    def take(self, idx: np.ndarray) -> GlonassRecords:
        kw = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            kw[f.name] = tuple(v[i] for i in idx) if f.name == "sat_ids" else v[idx]
        return GlonassRecords(**kw)


def _deriv(state: np.ndarray, acc_ls: np.ndarray) -> np.ndarray:
    p, v = state[:, :3], state[:, 3:]
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    r2 = np.einsum("ij,ij->i", p, p)
    r = np.sqrt(r2)
    mu_r3 = MU_PZ90_M3PS2 / (r2 * r)
    j2 = 1.5 * J2_PZ90 * MU_PZ90_M3PS2 * AE_PZ90_M**2 / (r2 * r2 * r)
    z2r2 = 5.0 * z * z / r2
    w2 = OMEGA_PZ90_RPS**2
    ax = -mu_r3 * x - j2 * x * (1.0 - z2r2) + w2 * x + 2.0 * OMEGA_PZ90_RPS * v[:, 1]
    ay = -mu_r3 * y - j2 * y * (1.0 - z2r2) + w2 * y - 2.0 * OMEGA_PZ90_RPS * v[:, 0]
    az = -mu_r3 * z - j2 * z * (3.0 - z2r2)
    out = np.empty_like(state)
    out[:, :3] = v
    out[:, 3] = ax + acc_ls[:, 0]
    out[:, 4] = ay + acc_ls[:, 1]
    out[:, 5] = az + acc_ls[:, 2]
    return out


def glonass_states(
    rec: GlonassRecords, t_gps_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position (N,3), velocity (N,3), clock bias (N,) and drift (N,) of record ``k`` at
    ``t_gps_s[k]`` (model in the module docstring).  All satellites take the same number of
    RK4 steps, each with its own step length, so the loop is over steps, not satellites."""
    dt = np.asarray(t_gps_s, dtype=float) - rec.tb_gps_s
    dt = np.where(np.isfinite(dt), dt, np.nan)
    state = np.concatenate((rec.pos_m, rec.vel_mps), axis=1).astype(float)
    span = np.abs(dt[np.isfinite(dt)])
    n_steps = int(np.ceil(np.max(span, initial=0.0) / MAX_STEP_S))
    if n_steps:
        h = (dt / n_steps)[:, None]
        acc = rec.acc_mps2
        for _ in range(n_steps):
            k1 = _deriv(state, acc)
            k2 = _deriv(state + 0.5 * h * k1, acc)
            k3 = _deriv(state + 0.5 * h * k2, acc)
            k4 = _deriv(state + h * k3, acc)
            state = state + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    clk = rec.clk_bias_s + rec.clk_rel_freq * dt
    return state[:, :3], state[:, 3:], clk, rec.clk_rel_freq.astype(float)
