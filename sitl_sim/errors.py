"""Random error processes of the simulated world, and the seed plumbing that keeps them apart.

Every random process draws from its own child generator ``stream(seed, name, *sub)``,
a ``np.random.SeedSequence(seed, spawn_key=(STREAM_IDS[name], *sub))``: adding a new process
(a new name at the end of ``STREAM_IDS``) never changes the numbers of the others.  Each
stream is consumed in fixed-size blocks of the same shape per epoch, so that drawing one
epoch at a time (the interactive :class:`~sitl_sim.world.World`) and many epochs at once
(the vectorised :func:`~sitl_sim.world.generate`) give the same numbers.

Processes:

* :class:`GaussMarkov` -- first-order Gauss-Markov, exact discretisation
  ``x[k+1] = a x[k] + sigma sqrt(1 - a^2) w[k]``, ``a = exp(-dt/tau)``, stationary start.
* :class:`ClockModel` -- receiver clock, two-state random walk (Groves 9.4.2.2):
  ``b' = d + w_b``, ``d' = w_d`` with PSDs ``q_b``, ``q_d``; exact discrete covariance
  ``Q = [[q_b dt + q_d dt^3/3, q_d dt^2/2], [q_d dt^2/2, q_d dt]]``.
* :class:`OrbitErrorModel` -- broadcast-minus-true satellite position (radial/along-track/
  cross-track frame) and clock as sums of sinusoids, as the paper fits broadcast against
  precise (IGS/CODE) orbits.
* :class:`AhrsModel` -- the autopilot's attitude report: truth plus a per-run constant and
  a tenth-size white jitter.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

STREAM_IDS: dict[str, int] = {
    "scenario": 0,  # origin, time, wall facing, humidity, UGV start
    "imu": 1,  # sub-keys: IMU_SUB below
    "gnss": 2,  # sub-keys: (receiver index, GNSS_SUB)
    "clock": 3,  # sub-keys: (receiver index, 0 init / 1 walk)
    "orbit": 4,
    "uwb": 5,  # sub-keys: UWB_SUB
    "ugv": 6,
    "ahrs": 7,
    "sat_clock": 8,  # the nominal constellation's satellite clocks (sitl_sim.orbits)
    "nav_origin": 9,  # an origin under a station's navigation file (sitl_sim.scenario)
}
"""Child-stream ids.  Append new names; never renumber (it would change old data sets)."""

IMU_SUB = {"init": 0, "accel_white": 1, "gyro_white": 2, "accel_gm": 3, "gyro_gm": 4}
GNSS_SUB = {
    "code": 0,
    "phase": 1,
    "doppler": 2,
    "mp_code": 3,
    "mp_phase": 4,
    "ambiguity": 5,
    "slip": 6,
    # the second frequency's own streams (the first frequency's numbers never change)
    "code_f2": 7,
    "phase_f2": 8,
    "doppler_f2": 9,
    "mp_code_f2": 10,
    "mp_phase_f2": 11,
    "ambiguity_f2": 12,
    "slip_f2": 13,
}
UWB_SUB = {"noise": 0, "outlier_u": 1, "outlier_sign": 2, "power": 3}
RECEIVER_INDEX = {"uav": 0, "ugv": 1, "ugv2": 2}


def stream(seed: int, name: str, *sub: int) -> np.random.Generator:
    """The child generator of process ``name`` (and sub-process ``sub``) for ``seed``."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(STREAM_IDS[name], *map(int, sub)))
    return np.random.default_rng(ss)


class GaussMarkov:
    """First-order Gauss-Markov process(es) of steady-state ``sigma`` and time constant ``tau``.

    ``x[k+1] = a x[k] + sigma sqrt(1 - a^2) w[k]`` with ``a = exp(-dt/tau)`` and unit normal
    ``w``: the exact discretisation of ``x' = -x/tau + sqrt(2 sigma^2/tau) n(t)``, so the
    lag-``k`` autocorrelation is ``a^k`` and the variance stays ``sigma^2``.  Works on any
    array shape (one channel per element); ``sigma`` and ``tau`` may broadcast against it."""

    def __init__(self, sigma, tau_s, dt_s: float):
        self.sigma = np.asarray(sigma, dtype=float)
        self.tau_s = np.asarray(tau_s, dtype=float)
        self.dt_s = float(dt_s)
        with np.errstate(divide="ignore"):
            self.a = np.where(self.tau_s > 0, np.exp(-self.dt_s / self.tau_s), 0.0)
        self.q = self.sigma * np.sqrt(1.0 - self.a**2)

    def start(self, w) -> np.ndarray:
        """A draw from the stationary distribution: ``sigma * w``."""
        return self.sigma * np.asarray(w, dtype=float)

    def step(self, x, w, restart=None) -> np.ndarray:
        """One step from ``x`` with unit normals ``w``; where ``restart`` is True the channel
        starts afresh from the stationary distribution (a satellite just acquired)."""
        x_new = self.a * np.asarray(x, dtype=float) + self.q * np.asarray(w, dtype=float)
        if restart is None:
            return x_new
        return np.where(restart, self.start(w), x_new)

    def sequence(self, w, x0=None) -> np.ndarray:
        """Run along axis 0 of ``w`` ``(K, ...)``: ``x[0] = a x0 + q w[0]`` (stationary start
        ``x[0] = sigma w[0]`` when ``x0`` is None), then the recursion.

        Vectorised in closed form, ``x[k] = a^k (x[-1] + sum_{j<=k} a^-j u[j])``, in blocks
        short enough that ``a^-j`` stays below 1e4 (so at most ~1e-12 relative rounding);
        a Python loop over 10^5 IMU samples would cost a large part of the time budget."""
        w = np.asarray(w, dtype=float)
        K = w.shape[0]
        out = np.empty_like(w)
        if K == 0:
            return out
        a_all = np.unique(self.a)
        if a_all.size != 1:
            raise ValueError("sequence() needs one time constant for all channels")
        a = float(a_all[0])
        u = np.broadcast_to(self.q, w.shape[1:]) * w
        if x0 is None:
            out[0] = self.start(w[0])
            prev, k0 = out[0], 1
        else:
            prev, k0 = np.asarray(x0, dtype=float) * np.ones(w.shape[1:]), 0
        if a <= 0.0:
            out[k0:] = u[k0:]
            return out
        block = max(1, int(np.log(1e4) / -np.log(a))) if a < 1.0 else K
        shape = (-1,) + (1,) * (w.ndim - 1)
        while k0 < K:
            k1 = min(K, k0 + block)
            j = np.arange(1, k1 - k0 + 1, dtype=float).reshape(shape)
            apow = a**j
            out[k0:k1] = apow * (prev + np.cumsum(u[k0:k1] / apow, axis=0))
            prev, k0 = out[k1 - 1], k1
        return out


class ClockModel:
    """Receiver clock bias (m) and drift (m/s) as a two-state random walk (module docstring).

    ``phi = [[1, dt], [0, 1]]``; process noise ``L w`` with ``L`` the Cholesky factor of the
    exact discrete ``Q``, two unit normals per step."""

    def __init__(self, q_bias_m2ps: float, q_drift_m2ps3: float, dt_s: float):
        dt = float(dt_s)
        self.dt_s = dt
        self.Q = np.array(
            [
                [q_bias_m2ps * dt + q_drift_m2ps3 * dt**3 / 3.0, q_drift_m2ps3 * dt**2 / 2.0],
                [q_drift_m2ps3 * dt**2 / 2.0, q_drift_m2ps3 * dt],
            ]
        )
        if np.all(self.Q == 0):
            self.L = np.zeros((2, 2))
        else:
            self.L = np.linalg.cholesky(self.Q + 1e-300 * np.eye(2))

    def sequence(self, x0, w) -> np.ndarray:
        """States after each of ``K`` steps from ``x0`` (2,), with unit normals ``w`` (K, 2).

        Closed form of the recursion: drift is the cumulative sum of its increments and the
        bias integrates the drift, so no Python loop over time."""
        w = np.asarray(w, dtype=float).reshape(-1, 2)
        n = w @ self.L.T  # (K, 2) increments [n_b, n_d]
        drift = x0[1] + np.cumsum(n[:, 1])
        drift_prev = np.concatenate(([x0[1]], drift[:-1]))
        bias = x0[0] + np.cumsum(drift_prev * self.dt_s + n[:, 0])
        return np.column_stack((bias, drift))


class OrbitErrorModel:
    """Broadcast-minus-true satellite orbit and clock: a sum of sinusoids per satellite.

    In the radial/along/cross frame of the true orbit (``r`` = position unit vector,
    ``c`` = unit orbit normal ``r x v``, ``a = c x r``), and for the clock (metres, ``c dt``)::

        e_j(t) = sum_k A_jk sin(2 pi t / P_k + phi_jk),   j in {R, A, C, clock}

    with periods ``P = (86164, 43082, 21541) s`` (sidereal day and its halves: once and twice
    per GPS revolution -- the signatures seen in broadcast-minus-IGS differences) evaluated
    on GPS time of day, random phases, and random amplitudes scaled so that each axis has
    the RMS ``sigma_rac_m[j]`` (clock: ``clock_sigma_m``) over a day.  Velocity error is the
    time derivative in the same frame (the frame's own rotation, ~1e-4 rad/s times the error,
    is neglected: < 1 mm/s)."""

    PERIODS_S = np.array([86164.0, 43082.0, 21541.0])

    def __init__(
        self,
        sat_ids: Sequence[str],
        sigma_rac_m: Sequence[float] | float,
        rng: np.random.Generator,
        clock_sigma_m: float = 0.0,
    ):
        self.sat_ids = tuple(sat_ids)
        self.index = {s: i for i, s in enumerate(self.sat_ids)}
        n = len(self.sat_ids)
        k = len(self.PERIODS_S)
        sig = np.append(np.broadcast_to(np.asarray(sigma_rac_m, dtype=float), (3,)), clock_sigma_m)
        w = np.abs(rng.standard_normal((n, 4, k))) + 0.2
        # sum of k sinusoids of amplitude A has mean square sum(A^2)/2
        amp = sig[None, :, None] * w * np.sqrt(2.0 / np.sum(w * w, axis=2, keepdims=True))
        phase = rng.uniform(0.0, 2.0 * np.pi, (n, 4, k))
        self.amp_m, self.phase_rad = amp[:, :3], phase[:, :3]
        self._clk_amp_m, self._clk_phase_rad = amp[:, 3], phase[:, 3]
        self.omega_rps = 2.0 * np.pi / self.PERIODS_S

    def rac(self, t_gps_s, idx) -> tuple[np.ndarray, np.ndarray]:
        """(error (..., 3), error rate (..., 3)) in R/A/C for satellites ``idx`` at ``t``."""
        t = np.asarray(t_gps_s, dtype=float)[..., None, None]
        arg = self.omega_rps * t + self.phase_rad[idx]
        amp = self.amp_m[idx]
        return np.sum(amp * np.sin(arg), axis=-1), np.sum(
            amp * self.omega_rps * np.cos(arg), axis=-1
        )

    def clock(self, t_gps_s, idx) -> np.ndarray:
        """Broadcast-minus-true satellite clock ``c (dt_bc - dt)`` (m) at ``t``."""
        t = np.asarray(t_gps_s, dtype=float)[..., None]
        arg = self.omega_rps * t + self._clk_phase_rad[idx]
        return np.sum(self._clk_amp_m[idx] * np.sin(arg), axis=-1)

    def ecef(self, t_gps_s, idx, pos_ecef_m, vel_ecef_mps) -> tuple[np.ndarray, np.ndarray]:
        """(position error, velocity error) in ECEF for true states ``pos``/``vel`` (..., 3)."""
        e_rac, de_rac = self.rac(t_gps_s, idx)
        r = np.asarray(pos_ecef_m, dtype=float)
        ur = r / np.linalg.norm(r, axis=-1, keepdims=True)
        c = np.cross(r, np.asarray(vel_ecef_mps, dtype=float))
        uc = c / np.linalg.norm(c, axis=-1, keepdims=True)
        ua = np.cross(uc, ur)
        pe = e_rac[..., 0:1] * ur + e_rac[..., 1:2] * ua + e_rac[..., 2:3] * uc
        ve = de_rac[..., 0:1] * ur + de_rac[..., 1:2] * ua + de_rac[..., 2:3] * uc
        return pe, ve


class AhrsModel:
    """The autopilot's attitude estimate (its AHRS, what MAVLink ATTITUDE reports): the true
    NED Euler angles plus an error per report ``k``::

        e_k = b + w_k,   b ~ N(0, diag(s^2)) once per run,   w_k ~ N(0, diag((s / 10)^2))

    with ``s = (tilt, tilt, heading)`` (rad): a levelling/heading offset that persists over
    the run and a tenth of it as report-to-report jitter.  ``b`` comes from the ``ahrs``
    stream's child 0, ``w`` from child 1 (one (3,) block per report, so the errors do not
    depend on how the run is chunked).  The angles are added to the Euler angles directly
    (for the small errors here the same as a rotation by them to first order)."""

    def __init__(self, tilt_sigma_rad: float, heading_sigma_rad: float, seed: int):
        rng = stream(seed, "ahrs", 0)
        self.sigma = np.array([tilt_sigma_rad, tilt_sigma_rad, heading_sigma_rad])
        self.bias_rad = self.sigma * rng.standard_normal(3)
        self._rng = stream(seed, "ahrs", 1)

    def errors(self, n: int) -> np.ndarray:
        """(n, 3) roll/pitch/yaw errors (rad) of the next ``n`` reports."""
        return self.bias_rad + 0.1 * self.sigma * self._rng.standard_normal((n, 3))

    def report(self, euler_true_rad: np.ndarray) -> np.ndarray:
        """(n, 3) reported roll/pitch/yaw of the true ``euler_true_rad`` (n, 3): truth plus
        :meth:`errors`, the yaw wrapped into ``[-pi, pi)`` (MAVLink ATTITUDE's range)."""
        eul = np.asarray(euler_true_rad, dtype=float) + self.errors(len(euler_true_rad))
        eul[:, 2] = np.mod(eul[:, 2] + np.pi, 2.0 * np.pi) - np.pi
        return eul
