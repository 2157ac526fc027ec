"""Strapdown inertial navigation in ECEF, and the quaternion utilities it rests on.

Frame choice: ECEF (Groves 2013, sec. 5.3), not the paper's ECI.  Every other quantity in
coopnav lives in ECEF (GNSS satellite positions, the UGV's anchor position, truth, the
shared :func:`~coopnav_mav.core.gravity.gravity_ecef`), so ECEF avoids an ECI<->ECEF rotation
per measurement and keeps the error-state model that of Groves eq. 14.48-14.50.  The two are
equivalent: the ECEF quaternion below is the paper's ECI one with the Earth's rotation
composed in exactly.

Mechanization, one IMU interval ``[t - dt, t]`` with mean specific force ``f_b`` and mean
angular rate ``w_ib_b`` (bias-corrected), body FRD:

* attitude: ``q_b2e(t) = q_E(-w_ie dt) (x) q_b2e(t - dt) (x) e_b``.  The Earth's rotation is a
  left factor and commutes with the body increment, so it is applied exactly; the body
  increment ``e_b`` solves ``de/dt = 1/2 e (x) [0, w(t)]`` from ``e = 1`` with Kutta's
  3rd-order Runge-Kutta (as the paper), ``w(t)`` linear through the interval means of the
  previous and this sample (so the Simpson-weighted stages integrate to exactly
  ``w_ib_b dt`` and coning is captured to 2nd order);
* velocity: ``dv_e = C_old (dv_b + 1/2 dtheta x dv_b) - 1/2 dt Omega_ie C_old dv_b``
  (rotation compensation of the body and of the Earth during the interval, Groves 5.97 /
  Savage), then ``v += dv_e + (g(r_mid) - 2 Omega_ie v_mid) dt`` (Groves 5.36);
* position: trapezoidal ``r += (v_old + v_new) dt / 2``.

Gravity: :func:`gravity_ecef` (J2 + centrifugal, the simulator's model) is evaluated every
``GRAVITY_REFRESH_S`` and linearised in between with its gradient
``-mu/|r|^3 (I - 3 r r^T/|r|^2) + diag(w^2, w^2, 0)``; over 0.1 s of flight the neglected
2nd-order term is ~1e-10 m/s^2, and the call itself costs more than the whole step.

The per-step code works on Python floats, not numpy arrays: the step is ~150 flops, where
numpy's per-call overhead would dominate (60,000 steps per 600 s flight).
"""

from __future__ import annotations

import math

import numpy as np

from coopnav_mav.core.frames import OMEGA_E_RPS, R_ned2ecef
from coopnav_mav.core.gravity import MU_M3PS2, gravity_ecef, gravity_xyz

GRAVITY_REFRESH_S = 0.1
"""Interval between exact gravity evaluations (linearised in between)."""

_W = OMEGA_E_RPS


# ---------------------------------------------------------------------------------------------
# quaternion utilities (Hamilton product, scalar first, q rotates body vectors into ECEF)
# ---------------------------------------------------------------------------------------------


def skew(v) -> np.ndarray:
    """``[v x]`` such that ``skew(a) @ b = a x b``."""
    x, y, z = (float(c) for c in v)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_mul(p, q) -> np.ndarray:
    """Hamilton product ``p (x) q`` of wxyz quaternions."""
    pw, px, py, pz = (float(c) for c in p)
    qw, qx, qy, qz = (float(c) for c in q)
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def quat_conj(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_normalize(q) -> np.ndarray:
    """Unit quaternion with a non-negative scalar part (one of the two equivalent signs)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def quat_from_rotvec(phi) -> np.ndarray:
    """``exp(phi/2)``: rotation by ``|phi|`` about ``phi/|phi|`` (small angles handled)."""
    phi = np.asarray(phi, dtype=float)
    a = float(np.linalg.norm(phi))
    if a < 1e-8:
        return quat_normalize(np.r_[1.0, 0.5 * phi])
    return np.r_[math.cos(0.5 * a), math.sin(0.5 * a) / a * phi]


def rotvec_from_quat(q) -> np.ndarray:
    """Inverse of :func:`quat_from_rotvec` (angle in ``[0, pi]``)."""
    q = quat_normalize(q)
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-12:
        return 2.0 * q[1:]
    return 2.0 * math.atan2(s, q[0]) / s * q[1:]


def quat_to_dcm(q) -> np.ndarray:
    """Rotation matrix ``C`` with ``v_e = C v_b`` for ``q_b2e``."""
    w, x, y, z = (float(c) for c in q)
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
            [s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)],
            [s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)],
        ]
    )


def dcm_to_quat(C) -> np.ndarray:
    """Quaternion of a rotation matrix (Shepperd's method: stable for every rotation)."""
    C = np.asarray(C, dtype=float)
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    cand = np.array([tr, C[0, 0], C[1, 1], C[2, 2]])
    i = int(np.argmax(cand))
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = [w, (C[2, 1] - C[1, 2]) / (4 * w), (C[0, 2] - C[2, 0]) / (4 * w)]
        q.append((C[1, 0] - C[0, 1]) / (4 * w))
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2 * C[0, 0] - tr)
        q = [(C[2, 1] - C[1, 2]) / (4 * x), x, (C[0, 1] + C[1, 0]) / (4 * x)]
        q.append((C[0, 2] + C[2, 0]) / (4 * x))
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2 * C[1, 1] - tr)
        q = [(C[0, 2] - C[2, 0]) / (4 * y), (C[0, 1] + C[1, 0]) / (4 * y), y]
        q.append((C[1, 2] + C[2, 1]) / (4 * y))
    else:
        z = 0.5 * math.sqrt(1.0 + 2 * C[2, 2] - tr)
        q = [(C[1, 0] - C[0, 1]) / (4 * z), (C[0, 2] + C[2, 0]) / (4 * z)]
        q += [(C[1, 2] + C[2, 1]) / (4 * z), z]
    return quat_normalize(np.array(q))


def quat_rotate(q, v) -> np.ndarray:
    """``q (x) v (x) q*`` for vectors ``(3,)`` or ``(N, 3)``."""
    return np.asarray(v, dtype=float) @ quat_to_dcm(q).T


def dcm_from_euler_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """``C_b^n = Rz(yaw) Ry(pitch) Rx(roll)`` (body FRD to local NED, aerospace sequence)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def q_b2e_from_euler(
    roll_rad: float, pitch_rad: float, yaw_rad: float, lat_rad: float, lon_rad: float
) -> np.ndarray:
    """Body-to-ECEF quaternion from NED Euler angles at geodetic (lat, lon)."""
    C = R_ned2ecef(lat_rad, lon_rad) @ dcm_from_euler_ned(roll_rad, pitch_rad, yaw_rad)
    return dcm_to_quat(C)


def euler_from_q_b2e(q, lat_rad: float, lon_rad: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians of ``q_b2e`` relative to NED at (lat, lon)."""
    Cbn = R_ned2ecef(lat_rad, lon_rad).T @ quat_to_dcm(q)
    pitch = -math.asin(max(-1.0, min(1.0, Cbn[2, 0])))
    roll = math.atan2(Cbn[2, 1], Cbn[2, 2])
    yaw = math.atan2(Cbn[1, 0], Cbn[0, 0])
    return roll, pitch, yaw


def body_rate_from_euler(euler: np.ndarray, deuler: np.ndarray) -> np.ndarray:
    """Body rate ``omega_nb^b`` (N, 3) (rad/s, FRD, relative to NED) of roll/pitch/yaw
    ``euler`` (N, 3) changing at ``deuler`` (N, 3), the 3-2-1 kinematics
    ``p = phi' - psi' sin(theta)``, ``q = theta' cos(phi) + psi' sin(phi) cos(theta)``,
    ``r = -theta' sin(phi) + psi' cos(phi) cos(theta)``."""
    euler = np.asarray(euler, dtype=float)
    deuler = np.asarray(deuler, dtype=float)
    phi, th = euler[:, 0], euler[:, 1]
    dphi, dth, dpsi = deuler[:, 0], deuler[:, 1], deuler[:, 2]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    return np.column_stack(
        (dphi - dpsi * st, dth * cf + dpsi * sf * ct, -dth * sf + dpsi * cf * ct)
    )


def attitude_error_rotvec(q_true, q_est) -> np.ndarray:
    """ECEF-frame attitude error ``dpsi`` with ``C_true = exp([dpsi x]) C_est``."""
    return rotvec_from_quat(quat_mul(q_true, quat_conj(q_est)))


def gravity_gradient_ecef(r_ecef_m) -> np.ndarray:
    """``dg/dr`` (1/s^2) of the point-mass field plus the centrifugal term (J2's share of the
    gradient, ~0.1 %, is left out: the gradient only linearises between exact calls):
    ``-mu/|r|^3 (I - 3 u u^T) + diag(w^2, w^2, 0)``, ``u = r/|r|``."""
    return np.array(_gravity_gradient(np.asarray(r_ecef_m, dtype=float))).reshape(3, 3)


def _gravity_gradient(r: np.ndarray) -> list[float]:
    """:func:`gravity_gradient_ecef` row by row as 9 floats (the INS's linearisation; in
    floats because the matrix is 9 numbers, where numpy's per-call cost would dominate)."""
    rn = float(np.linalg.norm(r))
    ux, uy, uz = (float(c) / rn for c in r)
    c = -MU_M3PS2 / rn**3
    w2 = _W * _W
    xy, xz, yz = (c * (0.0 - 3.0 * a) for a in (ux * uy, ux * uz, uy * uz))
    return [
        c * (1.0 - 3.0 * (ux * ux)) + w2, xy, xz,
        xy, c * (1.0 - 3.0 * (uy * uy)) + w2, yz,
        xz, yz, c * (1.0 - 3.0 * (uz * uz)),
    ]  # fmt: skip


def level_attitude(f_b_mps2, yaw_rad: float, lat_rad: float, lon_rad: float) -> np.ndarray:
    """Coarse levelling: roll/pitch from a mean specific force (at rest it points up, i.e.
    ``f_b = -C_n^b g_n``), heading supplied; returns ``q_b2e``."""
    fx, fy, fz = (float(c) for c in f_b_mps2)
    roll = math.atan2(-fy, -fz)
    pitch = math.atan2(fx, math.hypot(fy, fz))
    return q_b2e_from_euler(roll, pitch, yaw_rad, lat_rad, lon_rad)


# ---------------------------------------------------------------------------------------------
# the strapdown integrator
# ---------------------------------------------------------------------------------------------


class Strapdown:
    """ECEF strapdown state and its per-sample update (see module docstring).

    Holds position ``r`` (m), velocity ``v`` (m/s), attitude ``q`` (q_b2e, wxyz), the
    accelerometer and gyro bias estimates ``ba``/``bg`` subtracted from every sample, and
    the running sums the process model needs between covariance steps: ``acc_dv`` (ECEF
    specific-force velocity increment) and ``acc_dt``.  Lists of floats, on purpose.
    """

    __slots__ = (
        "t",
        "r",
        "v",
        "q",
        "ba",
        "bg",
        "acc_dv",
        "acc_dt",
        "_w_prev",
        "_g0",
        "_G",
        "_rg",
        "_tg",
        "n_steps",
        "_earth",
    )

    def __init__(self, t_gps_s: float, pos_ecef_m, vel_ecef_mps, q_b2e_wxyz) -> None:
        self.t = float(t_gps_s)
        self.r = [float(c) for c in pos_ecef_m]
        self.v = [float(c) for c in vel_ecef_mps]
        self.q = [float(c) for c in quat_normalize(q_b2e_wxyz)]
        self.ba = [0.0, 0.0, 0.0]
        self.bg = [0.0, 0.0, 0.0]
        self.acc_dv = [0.0, 0.0, 0.0]
        self.acc_dt = 0.0
        self._w_prev: list[float] | None = None
        self.n_steps = 0
        self._earth = (math.nan, 1.0, 0.0)  # (dt, cos, -sin) of the Earth's turn in dt
        self.refresh_gravity()

    # -- gravity linearisation ----------------------------------------------------------
    def refresh_gravity(self) -> None:
        self._g0 = list(gravity_xyz(*self.r))
        self._G = _gravity_gradient(np.array(self.r))
        self._rg = list(self.r)
        self._tg = 0.0

    def gravity(self) -> np.ndarray:
        """Exact gravity at the current position (for callers; the step linearises)."""
        return gravity_ecef(np.array(self.r))

    # -- accessors -------------------------------------------------------------------------
    def pos(self) -> np.ndarray:
        return np.array(self.r)

    def vel(self) -> np.ndarray:
        return np.array(self.v)

    def quat(self) -> np.ndarray:
        return np.array(self.q)

    def dcm(self) -> np.ndarray:
        return quat_to_dcm(self.q)

    def take_increments(self) -> tuple[np.ndarray, float]:
        """Return and clear ``(acc_dv, acc_dt)`` since the last call."""
        dv, dt = np.array(self.acc_dv), self.acc_dt
        self.acc_dv = [0.0, 0.0, 0.0]
        self.acc_dt = 0.0
        return dv, dt

    # -- feedback (closed loop) ------------------------------------------------------------
    def correct(self, dpsi, dv, dr, dba, dbg) -> None:
        """Apply an error-state estimate: ``C <- exp([dpsi x]) C``, ``v += dv``, ``r += dr``,
        ``ba += dba``, ``bg += dbg`` (the error state is then zero by construction)."""
        q = quat_normalize(quat_mul(quat_from_rotvec(dpsi), self.q))
        self.q = [float(c) for c in q]
        for i in range(3):
            self.v[i] += float(dv[i])
            self.r[i] += float(dr[i])
            self.ba[i] += float(dba[i])
            self.bg[i] += float(dbg[i])
            if self._w_prev is not None:
                self._w_prev[i] -= float(dbg[i])
        self.refresh_gravity()

    # -- one IMU interval --------------------------------------------------------------------
    def step(
        self,
        t_gps_s: float,
        dt: float,
        fx: float,
        fy: float,
        fz: float,
        wx: float,
        wy: float,
        wz: float,
    ) -> None:
        """Advance over ``[t - dt, t]`` with raw mean specific force / angular rate (body)."""
        ba, bg = self.ba, self.bg
        fx -= ba[0]
        fy -= ba[1]
        fz -= ba[2]
        wx -= bg[0]
        wy -= bg[1]
        wz -= bg[2]
        wp = self._w_prev
        if wp is None:
            px, py, pz = wx, wy, wz
        else:
            px, py, pz = wp
        self._w_prev = [wx, wy, wz]
        # rates at start / middle / end of the interval (linear through the interval means)
        ax, ay, az = 0.5 * (px + wx), 0.5 * (py + wy), 0.5 * (pz + wz)
        cx, cy, cz = 1.5 * wx - 0.5 * px, 1.5 * wy - 0.5 * py, 1.5 * wz - 0.5 * pz
        h = dt
        # RK3 (Kutta) for e' = 1/2 e (x) [0, w], e(0) = 1.  k = 1/2 e (x) w:
        # (ew, ev) (x) (0, w) = (-ev.w, ew w + ev x w)
        k1w, k1x, k1y, k1z = 0.0, 0.5 * ax, 0.5 * ay, 0.5 * az
        ew, ex, ey, ez = 1.0, 0.5 * h * k1x, 0.5 * h * k1y, 0.5 * h * k1z
        k2w = -0.5 * (ex * wx + ey * wy + ez * wz)
        k2x = 0.5 * (ew * wx + ey * wz - ez * wy)
        k2y = 0.5 * (ew * wy + ez * wx - ex * wz)
        k2z = 0.5 * (ew * wz + ex * wy - ey * wx)
        ew = 1.0 - h * k1w + 2 * h * k2w
        ex = -h * k1x + 2 * h * k2x
        ey = -h * k1y + 2 * h * k2y
        ez = -h * k1z + 2 * h * k2z
        k3w = -0.5 * (ex * cx + ey * cy + ez * cz)
        k3x = 0.5 * (ew * cx + ey * cz - ez * cy)
        k3y = 0.5 * (ew * cy + ez * cx - ex * cz)
        k3z = 0.5 * (ew * cz + ex * cy - ey * cx)
        s6 = h / 6.0
        ew = 1.0 + s6 * (k1w + 4 * k2w + k3w)
        ex = s6 * (k1x + 4 * k2x + k3x)
        ey = s6 * (k1y + 4 * k2y + k3y)
        ez = s6 * (k1z + 4 * k2z + k3z)

        # body velocity increment with rotation compensation 1/2 dtheta x dv
        dvx, dvy, dvz = fx * h, fy * h, fz * h
        tx, ty, tz = wx * h, wy * h, wz * h
        bx = dvx + 0.5 * (ty * dvz - tz * dvy)
        by = dvy + 0.5 * (tz * dvx - tx * dvz)
        bz = dvz + 0.5 * (tx * dvy - ty * dvx)
        # rotate into ECEF with the old attitude: v' = v + 2w (u x v) + 2 u x (u x v)
        qw, qx, qy, qz = self.q
        ux = qy * bz - qz * by
        uy = qz * bx - qx * bz
        uz = qx * by - qy * bx
        gx = bx + 2.0 * (qw * ux + qy * uz - qz * uy)
        gy = by + 2.0 * (qw * uy + qz * ux - qx * uz)
        gz = bz + 2.0 * (qw * uz + qx * uy - qy * ux)
        # Earth's rotation during the interval: -1/2 dt w_ie x (C dv)
        hw = 0.5 * h * _W
        gx, gy = gx + hw * gy, gy - hw * gx
        acc = self.acc_dv
        acc[0] += gx
        acc[1] += gy
        acc[2] += gz
        self.acc_dt += h

        # attitude: q <- q_E(-w dt) (x) q (x) e
        nw = qw * ew - qx * ex - qy * ey - qz * ez
        nx = qw * ex + qx * ew + qy * ez - qz * ey
        ny = qw * ey - qx * ez + qy * ew + qz * ex
        nz = qw * ez + qx * ey - qy * ex + qz * ew
        h_e, ce, se = self._earth  # q_E = (ce, 0, 0, se); the IMU's dt rarely changes
        if h_e != h:
            ang = 0.5 * _W * h
            ce, se = math.cos(ang), -math.sin(ang)
            self._earth = (h, ce, se)
        qw, qx, qy, qz = ce * nw - se * nz, ce * nx - se * ny, ce * ny + se * nx, ce * nz + se * nw
        inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        self.q = [qw * inv, qx * inv, qy * inv, qz * inv]

        # gravity at mid-interval (linearised about the last exact evaluation)
        r, v = self.r, self.v
        vx, vy, vz = v
        mx = r[0] + 0.5 * h * vx - self._rg[0]
        my = r[1] + 0.5 * h * vy - self._rg[1]
        mz = r[2] + 0.5 * h * vz - self._rg[2]
        G, g0 = self._G, self._g0
        grx = g0[0] + G[0] * mx + G[1] * my + G[2] * mz
        gry = g0[1] + G[3] * mx + G[4] * my + G[5] * mz
        grz = g0[2] + G[6] * mx + G[7] * my + G[8] * mz
        # Coriolis with the mid-interval velocity: -2 w_ie x v = 2w (vy, -vx, 0)
        hmx = vx + 0.5 * (gx + grx * h)
        hmy = vy + 0.5 * (gy + gry * h)
        nvx = vx + gx + (grx + 2.0 * _W * hmy) * h
        nvy = vy + gy + (gry - 2.0 * _W * hmx) * h
        nvz = vz + gz + grz * h
        self.v = [nvx, nvy, nvz]
        self.r = [
            r[0] + 0.5 * h * (vx + nvx),
            r[1] + 0.5 * h * (vy + nvy),
            r[2] + 0.5 * h * (vz + nvz),
        ]
        self.t = t_gps_s
        self.n_steps += 1
        self._tg += h
        if self._tg >= GRAVITY_REFRESH_S:
            self.refresh_gravity()
