"""Generic error-state Kalman filter pieces: gated Joseph update and state bookkeeping.

Update (Joseph form, Bucy & Joseph; filterpy's ``update`` computes the same thing)::

    S = H P H^T + R,   K = P H^T S^-1,   dx = K y
    P+ = (I - K H) P (I - K H)^T + K R K^T

with a chi-square innovation gate per measurement before it: the test ratio (ArduPilot's
``testRatio``)

    ratio_i = y_i^2 / (S_ii * gate_i),   accept when ratio_i <= 1,

``gate_i`` being the 1-dof chi-square quantile named by the constants below.  Rejected rows
are dropped from ``S``/``P H^T`` (no recomputation), then the accepted rows are fused as
one batch.  ``R`` is diagonal (every measurement model here has independent noise; the
correlated parts are states).

Written by hand rather than calling filterpy's ``ExtendedKalmanFilter.update`` for speed:
``S`` is factored with LAPACK's Cholesky (``dpotrf``/``dtrtri``, via scipy) instead of a
general inverse, and ``H``'s structurally zero columns (attitude, velocity, biases for
GNSS rows) are skipped when the caller names the non-zero ones.  The result equals
filterpy's to round-off (tests/unit/test_ekf.py), at ~0.7x its time
(tools/benchcases/filter.py).

:class:`ErrorState` holds ``P`` with a fixed core block followed by dynamic blocks keyed by
any hashable (``("G05", "amb")``): added when a satellite is acquired, removed when it is
lost, reset on a cycle slip.  Each dynamic state is a first-order Gauss-Markov process
(``tau`` finite), a constant (``tau = inf``) or a random walk (``q_rw`` > 0), and carries its
nominal (total-state) value in ``x``: closed-loop feedback adds ``dx`` to ``x`` and the error
state returns to zero.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Iterable
from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack  # scipy ships with filterpy; see report (add to deps)

CHI2_1DOF_P99 = 6.635
"""1-dof chi-square quantile at 0.99 (2.58 sigma)."""
CHI2_1DOF_P999 = 10.828
"""1-dof chi-square quantile at 0.999 (3.29 sigma): the default gate."""
CHI2_1DOF_P9999 = 15.137
"""1-dof chi-square quantile at 0.9999 (3.89 sigma)."""
CHI2_2DOF_P99 = 9.210
"""99 % quantile of chi-square with 2 degrees of freedom (a 2-D position's NEES)."""
CHI2_3DOF_P99 = 11.34
"""99 % quantile of chi-square with 3 degrees of freedom (a 3-D position's NEES), to the
two decimals the UWB study states its criterion in (exactly 11.345)."""


class UpdateResult(NamedTuple):
    """One gated update: the state correction, the new covariance and per-row diagnostics.

    (Immutable, like the frozen dataclasses elsewhere; a NamedTuple because it is built on
    every update and costs a third of a dataclass to construct.)"""

    dx: np.ndarray  # (n,) error-state estimate (zero when nothing was accepted)
    P: np.ndarray  # (n, n)
    innovation: np.ndarray  # (m,) y, all rows
    s_diag: np.ndarray  # (m,) prior innovation variance S_ii, all rows
    test_ratio: np.ndarray  # (m,) y^2 / (S_ii gate)
    accepted: np.ndarray  # (m,) bool

    @property
    def n_accepted(self) -> int:
        return int(np.count_nonzero(self.accepted))

    @property
    def n_rejected(self) -> int:
        return int(self.accepted.size - np.count_nonzero(self.accepted))


def _gain_t(S: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``K^T = S^-1 B^T`` via Cholesky (``S = L L^T``, ``S^-1 = L^-T L^-1``)."""
    L, info = lapack.dpotrf(S, lower=1, clean=1)
    if info == 0:
        Li, info = lapack.dtrtri(L, lower=1)
        if info == 0:
            return Li.T @ (Li @ B.T)
    # not positive definite numerically: fall back to a least-squares solve
    return np.linalg.lstsq(S, B.T, rcond=None)[0]


def joseph_update(
    P: np.ndarray,
    H: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    gate: np.ndarray | float = CHI2_1DOF_P999,
    cols: np.ndarray | None = None,
) -> UpdateResult:
    """Gated Joseph-form update (module docstring).

    ``P`` (n, n), ``H`` (m, n), innovations ``y = z - h(x)`` (m,), measurement variances
    ``r`` (m,), per-row chi-square ``gate`` (scalar or (m,); ``inf`` disables the gate) and
    optionally ``cols``, the indices of the columns where ``H`` may be non-zero."""
    if type(y) is not np.ndarray:
        y = np.asarray(y, dtype=float)
    if type(r) is not np.ndarray:
        r = np.asarray(r, dtype=float)
    if cols is None:
        Hc = H
        B = P @ H.T
        S = H @ B
    else:
        Hc = H[:, cols]
        B = P[:, cols] @ Hc.T
        S = H @ B  # cheaper than Hc @ B[cols]: no gather
    m = y.size
    S.flat[:: m + 1] += r
    s = S.diagonal()  # a view: S is not written below
    ratio = y * y / (s * gate)  # s > 0 for r > 0; a NaN innovation gives NaN
    ok = ratio <= 1.0  # NaN compares False: a NaN row is rejected
    n_ok = int(np.count_nonzero(ok))
    if n_ok == 0:
        return UpdateResult(np.zeros(P.shape[0]), P, y, s, ratio, ok)
    if n_ok < m:
        idx = np.flatnonzero(ok)
        S = S[np.ix_(idx, idx)]
        B = B[:, idx]
        Hc = Hc[idx]
        r = r[idx]
        yy = y[idx]
    else:
        yy = y
    Kt = _gain_t(S, B)
    K = Kt.T
    dx = K @ yy
    AP = P - K @ B.T  # (I - K H) P, using H P = B^T
    APHt = AP @ Hc.T if cols is None else AP[:, cols] @ Hc.T
    # (I - K H) P (I - K H)^T + K R K^T = AP - (AP H^T) K^T + (K R) K^T, one product
    Pn = AP + (K * r - APHt) @ Kt
    Pn += Pn.T
    Pn *= 0.5
    return UpdateResult(dx, Pn, y, s, ratio, ok)


def scalar_update(
    P: np.ndarray, h: np.ndarray, y: float, r: float, gate: float = CHI2_1DOF_P999
) -> UpdateResult:
    """One measurement row ``h`` (n,): the same gated Joseph update without matrices."""
    b = P @ h
    s = float(h @ b) + r
    ratio = y * y / (s * gate) if s > 0 else math.inf
    ok = np.array([ratio <= 1.0])
    yv, sv, rv = np.array([y]), np.array([s]), np.array([ratio])
    if not ok[0]:
        return UpdateResult(np.zeros(P.shape[0]), P, yv, sv, rv, ok)
    k = b / s
    dx = k * y
    A = P - np.outer(k, b)  # (I - k h) P
    Ah = A @ h
    Pn = A - np.outer(Ah, k) + r * np.outer(k, k)
    Pn += Pn.T
    Pn *= 0.5
    return UpdateResult(dx, Pn, yv, sv, rv, ok)


def iterated_scalar_update(
    P: np.ndarray,
    row: Callable[[np.ndarray], tuple[float, np.ndarray]],
    z: float,
    r: float,
    gate: float = CHI2_1DOF_P999,
    n_iter: int = 3,
) -> UpdateResult:
    """Iterated EKF (Gauss-Newton) update of one nonlinear measurement (Bell & Cathey 1993).

    ``row(delta)`` returns ``(h(x + delta), dh/dx at x + delta)`` for an error-state offset
    ``delta``.  Iterate ``delta <- K_i (z - h(x + delta) + H_i delta)`` with
    ``K_i = P H_i^T / (H_i P H_i^T + r)``; the gate uses the prior innovation; the final
    covariance is the Joseph form with the last ``H``/``K``.  One iteration is the EKF."""
    n = P.shape[0]
    delta = np.zeros(n)
    pred, h = row(delta)
    y0 = z - pred
    b = P @ h
    s0 = float(h @ b) + r
    ratio = y0 * y0 / (s0 * gate) if s0 > 0 else math.inf
    yv, sv, rv = np.array([y0]), np.array([s0]), np.array([ratio])
    if not ratio <= 1.0:
        return UpdateResult(np.zeros(n), P, yv, sv, rv, np.array([False]))
    for it in range(n_iter):
        if it:
            pred, h = row(delta)
            b = P @ h
        s = float(h @ b) + r
        k = b / s
        delta = k * (z - pred + float(h @ delta))
    A = P - np.outer(k, b)
    Ah = A @ h
    Pn = A - np.outer(Ah, k) + r * np.outer(k, k)
    Pn += Pn.T
    Pn *= 0.5
    return UpdateResult(delta, Pn, yv, sv, rv, np.array([True]))


class ErrorState:
    """Covariance of a core error state plus keyed dynamic states, with their nominals.

    ``P`` is ``(n, n)``; ``x`` ``(n,)`` holds the nominal (total) values of the states the
    caller keeps here (the dynamic ones and any core entries it chooses); ``tau``, ``sigma``
    and ``q_rw`` give each dynamic state's dynamics (see module docstring)."""

    __slots__ = ("n_core", "P", "x", "keys", "_index", "tau", "sigma", "q_rw")

    def __init__(self, P_core: np.ndarray, x_core: np.ndarray | None = None) -> None:
        P_core = np.asarray(P_core, dtype=float)
        self.n_core = P_core.shape[0]
        self.P = P_core.copy()
        self.x = np.zeros(self.n_core) if x_core is None else np.asarray(x_core, float).copy()
        self.keys: list[Hashable] = []
        self._index: dict[Hashable, int] = {}
        self.tau = np.zeros(0)
        self.sigma = np.zeros(0)
        self.q_rw = np.zeros(0)

    @property
    def n(self) -> int:
        return self.P.shape[0]

    def index(self, key: Hashable) -> int | None:
        return self._index.get(key)

    def indices(self, keys: Iterable[Hashable]) -> np.ndarray:
        """Indices of ``keys`` (-1 where absent)."""
        get = self._index.get
        return np.fromiter((get(k, -1) for k in keys), dtype=np.int64)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._index

    def add(
        self,
        keys: list[Hashable],
        x0: np.ndarray,
        var0: np.ndarray,
        tau_s: np.ndarray,
        sigma: np.ndarray,
        q_rw: np.ndarray | None = None,
    ) -> np.ndarray:
        """Append dynamic states (uncorrelated with the rest); returns their indices."""
        k = len(keys)
        if k == 0:
            return np.zeros(0, dtype=np.int64)
        if any(key in self._index for key in keys):
            raise KeyError(f"state(s) already present: {[x for x in keys if x in self._index]}")
        n = self.n
        P = np.zeros((n + k, n + k))
        P[:n, :n] = self.P
        P[np.arange(n, n + k), np.arange(n, n + k)] = np.broadcast_to(var0, (k,))
        self.P = P
        self.x = np.concatenate((self.x, np.broadcast_to(np.asarray(x0, float), (k,))))
        self.tau = np.concatenate((self.tau, np.broadcast_to(np.asarray(tau_s, float), (k,))))
        self.sigma = np.concatenate((self.sigma, np.broadcast_to(np.asarray(sigma, float), (k,))))
        q = np.zeros(k) if q_rw is None else np.broadcast_to(np.asarray(q_rw, float), (k,))
        self.q_rw = np.concatenate((self.q_rw, q))
        for j, key in enumerate(keys):
            self._index[key] = n + j
        self.keys.extend(keys)
        return np.arange(n, n + k)

    def remove(self, keys: Iterable[Hashable]) -> None:
        """Drop dynamic states (their rows and columns)."""
        idx = sorted({self._index[k] for k in keys if k in self._index})
        if not idx:
            return
        keep = np.ones(self.n, dtype=bool)
        keep[idx] = False
        self.P = self.P[np.ix_(keep, keep)]
        self.x = self.x[keep]
        dyn_keep = keep[self.n_core :]
        self.tau = self.tau[dyn_keep]
        self.sigma = self.sigma[dyn_keep]
        self.q_rw = self.q_rw[dyn_keep]
        self.keys = [k for k, kp in zip(self.keys, dyn_keep, strict=True) if kp]
        self._index = {k: self.n_core + j for j, k in enumerate(self.keys)}

    def reset(self, key: Hashable, x0: float, var0: float) -> None:
        """Re-initialise one dynamic state: new nominal, no correlations, variance ``var0``."""
        i = self._index[key]
        self.P[i, :] = 0.0
        self.P[:, i] = 0.0
        self.P[i, i] = var0
        self.x[i] = x0

    def propagate(self, Phi_core: np.ndarray, Q_core: np.ndarray, dt: float) -> None:
        """``P <- Phi P Phi^T + Q`` with the core ``Phi``/``Q`` and each dynamic state's
        own scalar transition over ``dt``; GM nominals decay toward zero."""
        d = self._decay(dt)
        self.P = self.propagated(Phi_core, Q_core, dt, d)
        if d.size:
            self.x[self.n_core :] *= d

    def _decay(self, dt: float) -> np.ndarray:
        tau = self.tau
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            return np.where(np.isfinite(tau) & (tau > 0), np.exp(-dt / tau), 1.0)

    def propagated(
        self, Phi_core: np.ndarray, Q_core: np.ndarray, dt: float, d: np.ndarray | None = None
    ) -> np.ndarray:
        """The propagated covariance of :meth:`propagate`, without changing the state."""
        c = self.n_core
        P = self.P
        if self.n == c:
            return Phi_core @ P @ Phi_core.T + Q_core
        if d is None:
            d = self._decay(dt)
        qd = np.where(d < 1.0, self.sigma**2 * (1.0 - d * d), 0.0) + self.q_rw * dt
        Pcc = Phi_core @ P[:c, :c] @ Phi_core.T + Q_core
        Pcd = (Phi_core @ P[:c, c:]) * d
        Pdd = P[c:, c:] * np.outer(d, d)
        Pdd[np.diag_indices_from(Pdd)] += qd
        Pn = np.empty_like(P)
        Pn[:c, :c] = Pcc
        Pn[:c, c:] = Pcd
        Pn[c:, :c] = Pcd.T
        Pn[c:, c:] = Pdd
        return Pn

    def set_sigma(self, key: Hashable, sigma: float) -> None:
        """Change a GM state's steady-state sigma (its process noise follows)."""
        self.sigma[self._index[key] - self.n_core] = sigma
