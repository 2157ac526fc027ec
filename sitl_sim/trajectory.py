"""UAV trajectories as closed-form functions of time, and their truth in ECEF.

Every trajectory gives position, velocity, acceleration and jerk in the scenario's ENU frame
(fixed to the Earth at the origin, ground level) and a yaw angle with its rate, all exact
(analytic derivatives, no finite differences), so that the IMU built from them is exact:

* :class:`Hover` -- a point with a small sway: per axis a sum of two sinusoids; yaw fixed
  (facing the wall) plus a small sinusoidal sway.
* :class:`Loiter` -- a circle flown at constant speed with a slow altitude oscillation; yaw
  along the velocity.
* :class:`Racetrack` -- a closed "stadium" along a street of heading ``psi``:
  ``s(u) = (L/2) sin u`` along the street and ``c(u) = (W/2) tanh(k cos u) / tanh(k)`` across
  it, ``u = 2 pi t / T + u0``.  Where ``cos u`` is large the tanh saturates and the path is a
  straight line at ``c = +-W/2`` flown at the top speed ``pi L / T``; near ``cos u = 0`` the
  cross coordinate swings over while the along coordinate turns round: the end turns.
  Unlike straight lines joined by exact semicircles (whose curvature, and so acceleration
  and bank angle, jump at the joins), this curve is analytic, so acceleration, jerk and
  attitude are continuous (flyable) and the speed is smooth (slower in the turns).

Attitude (:func:`euler_from_kinematics`): yaw from the trajectory; pitch and roll from the
horizontal acceleration in the yaw frame as a multirotor tilts to accelerate (and as a
coordinated turn banks): ``theta = -atan(a_fwd / g0)``, ``phi = atan(a_right / g0)``, whose
rates follow from the jerk.  The body frame is FRD, Euler angles 3-2-1 with respect to a
fixed NED frame at the origin, so ``omega_eb^b`` is the usual Euler-rate map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from coopnav_mav.core.frames import LocalFrame, R_ned2ecef
from coopnav_mav.core.ins import body_rate_from_euler

G0_MPS2 = 9.80665  # only for the cosmetic tilt law, not for the IMU physics


@dataclass(frozen=True, slots=True, eq=False)
class Kinematics:
    """Analytic kinematics in the local ENU frame at times ``t_rel_s`` (N,)."""

    pos_enu_m: np.ndarray  # (N, 3)
    vel_enu_mps: np.ndarray
    acc_enu_mps2: np.ndarray
    jerk_enu_mps3: np.ndarray
    yaw_rad: np.ndarray  # (N,) azimuth of the body x axis, clockwise from north
    yaw_rate_rps: np.ndarray  # (N,)


def _sinusoids(t, amp, omega, phase) -> tuple[np.ndarray, ...]:
    """Sum over the last axis of ``amp sin(omega t + phase)`` and its first 3 derivatives.

    ``amp``/``omega``/``phase`` shaped (3, K): one row per ENU axis."""
    t = np.asarray(t, dtype=float)[:, None, None]
    arg = omega * t + phase
    s, c = np.sin(arg), np.cos(arg)
    p = np.sum(amp * s, axis=-1)
    v = np.sum(amp * omega * c, axis=-1)
    a = np.sum(-amp * omega**2 * s, axis=-1)
    j = np.sum(-amp * omega**3 * c, axis=-1)
    return p, v, a, j


def _yaw_along_velocity(v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Yaw = azimuth of the horizontal velocity and its rate (needs a nonzero ground speed)."""
    ve, vn = v[:, 0], v[:, 1]
    yaw = np.arctan2(ve, vn)
    rate = (vn * a[:, 0] - ve * a[:, 1]) / (ve * ve + vn * vn)
    return yaw, rate


@dataclass(frozen=True, slots=True)
class Hover:
    """Hold ``center_enu_m`` with a sway of about ``sway_m`` per horizontal axis."""

    center_enu_m: tuple[float, float, float] = (0.0, 0.0, 30.0)
    sway_m: float = 0.5
    sway_period_s: float = 20.0
    yaw_rad: float = 0.0
    yaw_sway_rad: float = np.radians(3.0)

    def kinematics(self, t_rel_s) -> Kinematics:
        t = np.asarray(t_rel_s, dtype=float)
        base = 2.0 * np.pi / self.sway_period_s
        # two incommensurate tones per axis so that the motion never exactly repeats
        omega = base * np.array([[1.0, 2.618], [0.786, 1.902], [0.618, 1.414]])
        amp = self.sway_m * np.array([[1.0, 0.3], [1.0, 0.3], [0.4, 0.1]])
        phase = np.array([[0.0, 1.0], [1.3, 0.2], [2.1, 0.7]])
        p, v, a, j = _sinusoids(t, amp, omega, phase)
        p = p + np.asarray(self.center_enu_m, dtype=float)
        wy = 2.0 * np.pi / (3.1 * self.sway_period_s)
        yaw = self.yaw_rad + self.yaw_sway_rad * np.sin(wy * t)
        rate = self.yaw_sway_rad * wy * np.cos(wy * t)
        return Kinematics(p, v, a, j, yaw, rate)


@dataclass(frozen=True, slots=True)
class Loiter:
    """A circle of ``radius_m`` round ``center_enu_m`` in ``period_s`` (clockwise seen from
    above when ``clockwise``), height oscillating by ``height_amp_m``."""

    center_enu_m: tuple[float, float, float] = (0.0, 0.0, 30.0)
    radius_m: float = 10.0
    period_s: float = 60.0
    height_amp_m: float = 2.0
    height_period_s: float = 90.0
    clockwise: bool = True
    phase_rad: float = 0.0

    def kinematics(self, t_rel_s) -> Kinematics:
        t = np.asarray(t_rel_s, dtype=float)
        w = (1.0 if self.clockwise else -1.0) * 2.0 * np.pi / self.period_s
        wz = 2.0 * np.pi / self.height_period_s
        r = self.radius_m
        h = self.height_amp_m
        amp = np.array([[r, 0.0], [r, 0.0], [h, 0.0]])
        omega = np.array([[w, 0.0], [w, 0.0], [wz, 0.0]])
        # east = r sin(w t + ph), north = r cos(w t + ph) = r sin(w t + ph + pi/2)
        phase = np.array([[self.phase_rad, 0.0], [self.phase_rad + np.pi / 2, 0.0], [0.0, 0.0]])
        p, v, a, j = _sinusoids(t, amp, omega, phase)
        p = p + np.asarray(self.center_enu_m, dtype=float)
        yaw, rate = _yaw_along_velocity(v, a)
        return Kinematics(p, v, a, j, yaw, rate)


@dataclass(frozen=True, slots=True)
class Racetrack:
    """The analytic stadium of the module docstring along a street of azimuth ``heading_rad``."""

    center_enu_m: tuple[float, float, float] = (0.0, 0.0, 30.0)
    heading_rad: float = 0.0
    length_m: float = 200.0
    width_m: float = 16.0
    lap_period_s: float = 80.0
    sharpness: float = 3.0
    height_amp_m: float = 3.0
    height_period_s: float = 110.0
    phase_rad: float = 0.0

    def kinematics(self, t_rel_s) -> Kinematics:
        t = np.asarray(t_rel_s, dtype=float)
        w = 2.0 * np.pi / self.lap_period_s
        u = w * t + self.phase_rad
        su, cu = np.sin(u), np.cos(u)
        half_l = self.length_m / 2.0
        # along the street: (L/2) sin u; d^n/dt^n = w^n d^n/du^n
        along = (half_l * su, half_l * w * cu, -half_l * w**2 * su, -half_l * w**3 * cu)
        # across: (W/2) tanh(g)/tanh(k), g = k cos u; chain rule written out (tested by FD)
        k = self.sharpness
        scale = self.width_m / 2.0 / np.tanh(k)
        g1, g2, g3 = -k * su, -k * cu, k * su
        T = np.tanh(k * cu)
        S = 1.0 - T * T  # sech^2
        c1 = S * g1
        c2 = -2.0 * T * S * g1**2 + S * g2
        c3 = S * g1**3 * (4.0 * T * T - 2.0 * S) - 6.0 * T * S * g1 * g2 + S * g3
        cross = (scale * T, scale * w * c1, scale * w**2 * c2, scale * w**3 * c3)
        sh, ch = np.sin(self.heading_rad), np.cos(self.heading_rad)
        wz = 2.0 * np.pi / self.height_period_s
        hz = self.height_amp_m
        sz, cz = np.sin(wz * t), np.cos(wz * t)
        up = (hz * sz, hz * wz * cz, -hz * wz**2 * sz, -hz * wz**3 * cz)
        ce = np.asarray(self.center_enu_m, dtype=float)
        out = []
        for i in range(4):
            c0 = ce if i == 0 else np.zeros(3)
            # street axis (sin h, cos h), its right (cos h, -sin h)
            e = c0[0] + along[i] * sh + cross[i] * ch
            n = c0[1] + along[i] * ch - cross[i] * sh
            out.append(np.column_stack((e, n, c0[2] + up[i])))
        yaw, rate = _yaw_along_velocity(out[1], out[2])
        return Kinematics(out[0], out[1], out[2], out[3], yaw, rate)


Trajectory = Hover | Loiter | Racetrack


MISSION_WAYPOINTS = 32
"""Waypoints a closed trajectory's mission has per lap (chords within a metre of the
racetrack's turns)."""


def mission_of(traj, n: int = MISSION_WAYPOINTS) -> tuple[np.ndarray, float, bool]:
    """What the UAV's autopilot would fly the trajectory as: ``(waypoints (K, 3) ENU,
    cruise speed m/s (NaN: none), cyclic)``.  A hover is one loiter point; a loiter or a
    racetrack is ``n`` waypoints round one lap at the nominal height, repeated, at the
    lap's mean ground speed."""
    c = np.asarray(traj.center_enu_m, dtype=float)
    if isinstance(traj, Hover):
        return c[None, :].copy(), float("nan"), False
    period = traj.period_s if isinstance(traj, Loiter) else traj.lap_period_s
    k = traj.kinematics(np.arange(n) * period / n)
    wps = k.pos_enu_m.copy()
    wps[:, 2] = c[2]
    lap = float(np.sum(np.linalg.norm(np.diff(np.vstack((wps, wps[:1])), axis=0)[:, :2], axis=1)))
    return wps, lap / period, True


def euler_from_kinematics(k: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """Euler angles ``(roll, pitch, yaw)`` (N, 3) and their rates (N, 3), radians (docstring)."""
    psi, dpsi = k.yaw_rad, k.yaw_rate_rps
    sp, cp = np.sin(psi), np.cos(psi)
    ae, an = k.acc_enu_mps2[:, 0], k.acc_enu_mps2[:, 1]
    je, jn = k.jerk_enu_mps3[:, 0], k.jerk_enu_mps3[:, 1]
    a_f = ae * sp + an * cp
    a_r = ae * cp - an * sp
    da_f = je * sp + jn * cp + dpsi * a_r
    da_r = je * cp - jn * sp - dpsi * a_f
    g = G0_MPS2
    roll = np.arctan(a_r / g)
    pitch = -np.arctan(a_f / g)
    droll = da_r * g / (g * g + a_r * a_r)
    dpitch = -da_f * g / (g * g + a_f * a_f)
    return np.column_stack((roll, pitch, psi)), np.column_stack((droll, dpitch, dpsi))


def dcm_b2ned(euler: np.ndarray) -> np.ndarray:
    """``C_b^n = Rz(yaw) Ry(pitch) Rx(roll)`` (N, 3, 3) from Euler angles (N, 3)."""
    phi, th, psi = euler[:, 0], euler[:, 1], euler[:, 2]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(th), np.sin(th)
    cs, ss = np.cos(psi), np.sin(psi)
    C = np.stack(
        (
            ct * cs, -cf * ss + sf * st * cs, sf * ss + cf * st * cs,
            ct * ss, cf * cs + sf * st * ss, -sf * cs + cf * st * ss,
            -st, sf * ct, cf * ct,
        ),
        axis=-1,
    )  # fmt: skip
    return C.reshape(-1, 3, 3)


@dataclass(frozen=True, slots=True, eq=False)
class TruthEcef:
    """Vehicle truth in ECEF at times (N,): position, velocity, acceleration (w.r.t. the
    Earth frame), body-to-ECEF DCM and the body rate w.r.t. the Earth ``omega_eb^b``."""

    pos_ecef_m: np.ndarray
    vel_ecef_mps: np.ndarray
    acc_ecef_mps2: np.ndarray
    C_b2e: np.ndarray  # (N, 3, 3)
    w_eb_b_rps: np.ndarray

    def q_b2e_wxyz(self) -> np.ndarray:
        """Attitude quaternions (N, 4), scalar first, scalar part >= 0."""
        q = Rotation.from_matrix(self.C_b2e).as_quat()  # x, y, z, w
        q = np.column_stack((q[:, 3], q[:, :3]))
        return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def truth_ecef(traj: Trajectory, frame: LocalFrame, t_rel_s) -> TruthEcef:
    """ECEF truth of ``traj`` at ``t_rel_s``.  The ENU frame is fixed to the Earth, so ECEF
    velocity and acceleration (relative to the Earth frame) are the ENU ones rotated."""
    k = traj.kinematics(t_rel_s)
    R = frame.R_enu2ecef
    pos = frame.enu2ecef(k.pos_enu_m)
    vel = k.vel_enu_mps @ R.T
    acc = k.acc_enu_mps2 @ R.T
    euler, deuler = euler_from_kinematics(k)
    C_bn = dcm_b2ned(euler)
    C_be = R_ned2ecef(frame.lat0_rad, frame.lon0_rad) @ C_bn
    return TruthEcef(pos, vel, acc, C_be, body_rate_from_euler(euler, deuler))
