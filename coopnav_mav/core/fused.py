"""The companion's fused state between GNSS epochs: what the autopilot outputs carry
(ODOMETRY, GPS_INPUT, GLOBAL_POSITION_SENSOR; ``coopnav_mav.link.navmsgs``).

The navigator reports once per GNSS epoch ``k`` (a :class:`~coopnav_mav.core.types.NavSolution`
and its :class:`~coopnav_mav.core.navigator.NavSnapshot`).  Between epochs the outputs,
at their own rate (10 Hz by default), carry that solution extrapolated at constant
velocity to the output's instant ``t`` (the data's time, never a clock)::

    r(t) = r_k + v_k dt,   v(t) = v_k,   dt = t - t_k
    P(t) = Phi P_k Phi^T,  Phi = [[I, dt I], [0, I]]

``P_k`` the joint position/velocity covariance of the epoch's reported solution (ECEF, its
snapshot's ``P``: with the ranges' spheres and the start-up's mixture in it, as the
solution's own position covariance).  What this leaves out is the acceleration over at
most one epoch: the hovering UAV's sway (0.5 m at a 20 s period, 0.05 m/s^2) moves it by
``a dt^2 / 2`` <= 2.5 cm in 1 s, against metres of sigma; a manoeuvring vehicle at
1 m/s^2 would be 0.5 m off at the end of the epoch, which the sigma does not say (the
navigator's INS between epochs would; it reports only at epochs).  The attitude is the
epoch's, held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.process import ATT, POS, VEL
from coopnav_mav.core.types import NavSolution

PV = np.r_[POS, VEL]  # the filter's position then velocity rows, in that order


@dataclass(frozen=True, slots=True, eq=False)
class FusedState:
    """The solution of the epoch at ``epoch_t_gps_s``, as at ``t_gps_s`` (ECEF, SI)."""

    t_gps_s: float
    epoch_t_gps_s: float
    epoch_seq: int
    pos_ecef_m: np.ndarray  # (3,)
    vel_ecef_mps: np.ndarray  # (3,)
    cov_pv_ecef: np.ndarray  # (6, 6): position (m) then velocity (m/s), ECEF
    q_b2e_wxyz: np.ndarray  # (4,) body FRD -> ECEF, NaN when unknown
    att_cov_ecef_rad2: np.ndarray  # (3, 3) the attitude error's (rotation vector, ECEF axes)
    num_sats_used: int = 0

    @classmethod
    def of_epoch(cls, sol: NavSolution, P: np.ndarray, q_b2e_wxyz) -> FusedState:
        """From an epoch's solution and the full error-state covariance ``P`` of its
        snapshot (the filter's state order, :mod:`coopnav_mav.core.process`)."""
        P = np.asarray(P, dtype=float)
        return cls(
            t_gps_s=sol.t_gps_s,
            epoch_t_gps_s=sol.t_gps_s,
            epoch_seq=sol.epoch_seq,
            pos_ecef_m=np.asarray(sol.pos_ecef_m, float),
            vel_ecef_mps=np.asarray(sol.vel_ecef_mps, float),
            cov_pv_ecef=P[np.ix_(PV, PV)].copy(),
            q_b2e_wxyz=np.asarray(q_b2e_wxyz, float),
            att_cov_ecef_rad2=P[ATT, ATT].copy(),
            num_sats_used=sol.num_sats_used,
        )

    @property
    def age_s(self) -> float:
        """How far it has been extrapolated from its epoch."""
        return self.t_gps_s - self.epoch_t_gps_s

    def at(self, t_gps_s: float) -> FusedState:
        """The epoch's state extrapolated to ``t_gps_s`` (module docstring)."""
        if self.t_gps_s != self.epoch_t_gps_s:
            raise ValueError("extrapolate the epoch's state, not an extrapolated one")
        dt = float(t_gps_s) - self.epoch_t_gps_s
        phi = np.eye(6)
        phi[0:3, 3:6] = dt * np.eye(3)
        return FusedState(
            t_gps_s=float(t_gps_s),
            epoch_t_gps_s=self.epoch_t_gps_s,
            epoch_seq=self.epoch_seq,
            pos_ecef_m=self.pos_ecef_m + self.vel_ecef_mps * dt,
            vel_ecef_mps=self.vel_ecef_mps,
            cov_pv_ecef=phi @ self.cov_pv_ecef @ phi.T,
            q_b2e_wxyz=self.q_b2e_wxyz,
            att_cov_ecef_rad2=self.att_cov_ecef_rad2,
            num_sats_used=self.num_sats_used,
        )
