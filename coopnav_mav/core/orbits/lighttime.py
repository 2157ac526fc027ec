"""Signal flight time, transmit-time satellite states and the Sagnac (Earth-rotation) term.

Light-time equation (solved in the ECEF frame of the reception instant ``t_r``):

    tau = | R3(OMEGA_E tau) p_sat(t_r - tau) - p_rx | / c

where ``p_sat(t)`` is the satellite position in the ECEF frame *of t* and
``R3(a) = [[cos a, sin a, 0], [-sin a, cos a, 0], [0, 0, 1]]`` takes coordinates from the ECEF
frame of the transmit instant into the one of the reception instant (the Earth turned by
``OMEGA_E tau`` meanwhile).  ``tau`` is the geometric (vacuum) flight time; satellite and
receiver clock offsets are *not* part of it -- they are observables' business
(``pseudorange = c tau + c dt_rx - c dt_sv + ...``).  The fixed point is reached by plain
iteration, which contracts by ``|v_sat . los| / c ~ 1e-5`` per step, so three or four steps
reach numerical precision.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from coopnav_mav.core.orbits.base import (
    C_MPS,
    OMEGA_E_WGS84_RPS,
    OrbitSource,
    make_states,
    resolve_ids,
)
from coopnav_mav.core.types import SatStates

_TAU_GUESS_S = 0.075  # typical ground-to-MEO flight time (64-90 ms for GPS)
_TAU_TOL_S = 1e-14  # 3 um of range: well below any use, well above float64 noise
_MAX_ITER = 10

PerRow = Callable[[np.ndarray, tuple[str, ...]], SatStates]


def sagnac_rotate(
    pos_ecef_m: np.ndarray, tau_s: np.ndarray | float, omega_e_rps: float = OMEGA_E_WGS84_RPS
) -> np.ndarray:
    """Express positions given in the ECEF frame of transmit in the ECEF frame of reception.

    ``p_rx_frame = R3(omega_e * tau) p_tx_frame`` (see module docstring); works on ``(3,)``
    with scalar ``tau`` or on ``(N, 3)`` with ``(N,)`` ``tau``."""
    p = np.asarray(pos_ecef_m, dtype=float)
    theta = omega_e_rps * np.asarray(tau_s, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    x, y = p[..., 0], p[..., 1]
    return np.stack((c * x + s * y, -s * x + c * y, p[..., 2]), axis=-1)


def geometric_range_m(
    sat_pos_tx_ecef_m: np.ndarray,
    rx_pos_ecef_m: np.ndarray,
    tau_s: np.ndarray | None = None,
) -> np.ndarray:
    """Geometric range including the Sagnac term: ``| R3(OMEGA_E tau) p_sat - p_rx |``.

    ``sat_pos_tx_ecef_m`` (N, 3) are transmit-time positions in the transmit-time ECEF
    frame.  ``tau_s`` (N,) is their flight time; when omitted it is solved from the
    light-time equation with the satellite positions held fixed (exact for positions that
    :func:`transmit_states` returned, whose times already account for ``tau``)."""
    p = np.atleast_2d(np.asarray(sat_pos_tx_ecef_m, dtype=float))
    r = np.asarray(rx_pos_ecef_m, dtype=float).reshape(3)
    if tau_s is None:
        tau = np.linalg.norm(p - r, axis=1) / C_MPS
        for _ in range(3):  # the rotation changes range by < 40 m; two steps converge
            tau = np.linalg.norm(sagnac_rotate(p, tau) - r, axis=1) / C_MPS
    else:
        tau = np.broadcast_to(np.asarray(tau_s, dtype=float), (p.shape[0],))
    return np.linalg.norm(sagnac_rotate(p, tau) - r, axis=1)


def _per_row_evaluator(source: OrbitSource, t_anchor: float, ids: tuple[str, ...]) -> PerRow:
    """A function ``f(t_per_row, ids)`` evaluating each satellite at its own epoch.

    Sources of this package have a vectorised ``states_at``.  For foreign sources the states
    are taken once near the expected transmit time and moved along their velocity: over the
    +-20 ms by which real flight times differ from the guess, the neglected
    ``a dt^2 / 2`` is below 0.2 mm for MEO satellites."""
    states_at = getattr(source, "states_at", None)
    if callable(states_at):
        return lambda t, ids_: states_at(t, ids_)
    st0 = source.states(t_anchor, ids)

    def extrapolate(t: np.ndarray, ids_: tuple[str, ...]) -> SatStates:
        dt = t - st0.t_gps_s
        return make_states(
            float(np.mean(t)) if len(t) else t_anchor,
            ids_,
            st0.pos_ecef_m + st0.vel_ecef_mps * dt[:, None],
            st0.vel_ecef_mps,
            st0.clk_bias_s + st0.clk_drift_sps * dt,
            st0.clk_drift_sps,
            st0.valid,
        )

    return extrapolate


def transmit_states(
    source: OrbitSource,
    rx_pos_ecef_m: np.ndarray,
    t_rx_gps_s: float,
    sat_ids: Sequence[str] | None = None,
    rx_clock_s: float = 0.0,
) -> tuple[SatStates, np.ndarray]:
    """Satellite states at the transmit instants of signals received at ``t_rx_gps_s``.

    ``t_rx_gps_s`` is the reception time read on the receiver's clock and ``rx_clock_s`` that
    clock's offset from GPS time, so the true reception instant is
    ``t_r = t_rx_gps_s - rx_clock_s`` (a simulator passing true time leaves it at 0).
    Solves the light-time equation of the module docstring per satellite and returns

    * ``SatStates`` whose row ``i`` is the state at ``t_r - tau_s[i]`` in the ECEF frame of
      *that transmit instant* (not rotated: apply :func:`sagnac_rotate` or use
      :func:`geometric_range_m`).  Its ``t_gps_s`` field holds ``t_r``, the common
      reception instant, since the rows' epochs differ.
    * ``tau_s`` (N,): geometric flight times, NaN for invalid rows.
    """
    ids = resolve_ids(source.sat_ids, sat_ids)
    r = np.asarray(rx_pos_ecef_m, dtype=float).reshape(3)
    t_r = float(t_rx_gps_s) - float(rx_clock_s)
    evaluate = _per_row_evaluator(source, t_r - _TAU_GUESS_S, ids)
    tau = np.full(len(ids), _TAU_GUESS_S)
    for _ in range(_MAX_ITER):
        st = evaluate(t_r - tau, ids)
        tau_new = np.linalg.norm(sagnac_rotate(st.pos_ecef_m, tau) - r, axis=1) / C_MPS
        tau_new = np.where(st.valid, tau_new, _TAU_GUESS_S)  # keep NaN rows out of the test
        step = np.max(np.abs(tau_new - tau), initial=0.0)
        tau = tau_new
        if step < _TAU_TOL_S:
            break
    st = evaluate(t_r - tau, ids)  # states consistent with the returned tau
    tau = np.where(st.valid, tau, np.nan)
    out = make_states(
        t_r,
        ids,
        st.pos_ecef_m,
        st.vel_ecef_mps,
        st.clk_bias_s,
        st.clk_drift_sps,
        st.valid,
    )
    return out, tau
