"""Double-differenced pseudorange between a rover and a base receiver.

Each receiver sees the model of :mod:`coopnav_mav.core.models.pseudorange` with its own
satellite positions (each at its own transmit time) and satellite clock terms; the single
difference of satellite ``i`` (rover ``r`` minus base ``b``, metres) is::

    SD_i = (rho_r,i - rho_b,i) - (clk_r,i - clk_b,i) + (T_r,i - T_b,i) + c (dt_r - dt_b) + eps

and a double difference ``DD = D SD`` (:mod:`.dd`) cancels ``c (dt_r - dt_b)``.  ``rho`` is
the geometric range with the Sagnac rotation, ``T`` the shared Saastamoinen model at each
receiver's own height (its double difference is what differs between the two ends: the
residual of the zenith delay is left to the noise, millimetres over a few kilometres of
baseline and tens of metres of height).  The broadcast orbit error ``o`` enters as
``o . (u_r - u_b)``: about ``|o| |baseline| / range``, 0.2 mm for 1 m at 3 km, and is not
modelled; nor is the ionosphere (``I_r - I_b``: a few mm per km of baseline at most).

States (error = truth - estimate): the rover's position (``rover_cols``, ECEF) and,
optionally, the base's position error states ``base_cols`` mapped by ``M`` (3, k) as in
:mod:`coopnav_mav.core.models.uwb_range` (true base = ``b - M x_b``): for a moving base
(the UGV) they are its navigation solution's error, for a surveyed base there are none.
Partials::

    d DD / d r_rover = D J_r            J_r = -u_r^T + m dZ/dh up_r^T  (pseudorange.jacobian)
    d DD / d x_base  = D (J_b M)        (minus the base's range, whose true point is b - M x_b)

:func:`rows` writes them on an :class:`~coopnav_mav.core.ekf.ErrorState`; the navigator and
:class:`~coopnav_mav.core.rtk.baseline.BaselineFilter` use the same rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.atmosphere import STD_REL_HUMIDITY
from coopnav_mav.core.models import pseudorange
from coopnav_mav.core.models.pseudorange import GnssGeometry
from coopnav_mav.core.rtk import dd
from coopnav_mav.core.rtk.dd import BiasTerm, DdLayout

CODE_SIGMA_A_M = 0.3
"""Code noise of one receiver, ``sigma^2 = a^2 + b^2 / sin^2(el)``: RTKLIB's defaults
(phase 3 mm times its code/phase ratio of 100)."""
CODE_SIGMA_B_M = 0.3


@dataclass(frozen=True, slots=True, eq=False)
class PairGeometry:
    """Both receivers' geometry to the same satellites (same rows)."""

    rover: GnssGeometry
    base: GnssGeometry


def geometry(
    sat_pos_rover_ecef_m: np.ndarray,
    sat_pos_base_ecef_m: np.ndarray,
    rover_pos_ecef_m: np.ndarray,
    base_pos_ecef_m: np.ndarray,
    rel_humidity: float | None = None,
) -> PairGeometry:
    """Each receiver's :func:`~coopnav_mav.core.models.pseudorange.geometry` to the
    satellite positions at its own transmit instants (``(N, 3)`` each, same rows), the
    troposphere model at ``rel_humidity`` (the standard atmosphere's by default)."""
    h = STD_REL_HUMIDITY if rel_humidity is None else rel_humidity
    return PairGeometry(
        pseudorange.geometry(sat_pos_rover_ecef_m, rover_pos_ecef_m, h),
        pseudorange.geometry(sat_pos_base_ecef_m, base_pos_ecef_m, h),
    )


def single_difference(
    pg: PairGeometry, sat_clock_rover_m: np.ndarray, sat_clock_base_m: np.ndarray
) -> np.ndarray:
    """Predicted single differences per satellite ``(N,)`` without the receiver clocks."""
    r = pseudorange.predict(pg.rover, sat_clock_rover_m, 0.0, 0.0)
    b = pseudorange.predict(pg.base, sat_clock_base_m, 0.0, 0.0)
    return r - b


def predict(
    pg: PairGeometry,
    lay: DdLayout,
    sat_clock_rover_m: np.ndarray,
    sat_clock_base_m: np.ndarray,
    sd_bias_m: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Predicted double differences ``(M,)`` (module docstring), with the single
    differences' other terms ``sd_bias_m`` per signal (m: :func:`~.dd.signal_bias`)."""
    sd = single_difference(pg, sat_clock_rover_m, sat_clock_base_m)
    return lay.D @ (sd[lay.sat] + sd_bias_m)


def jacobian(pg: PairGeometry, lay: DdLayout) -> tuple[np.ndarray, np.ndarray]:
    """``(d DD / d r_rover (M, 3), d DD / d r_base (M, 3))``, ECEF positions."""
    J_r = pseudorange.jacobian(pg.rover)[:, :3]
    J_b = pseudorange.jacobian(pg.base)[:, :3]
    return lay.D @ J_r[lay.sat], -(lay.D @ J_b[lay.sat])


def noise(
    lay: DdLayout,
    el_rover_rad: np.ndarray,
    el_base_rad: np.ndarray,
    a_m: float = CODE_SIGMA_A_M,
    b_m: float = CODE_SIGMA_B_M,
    freq_scale: np.ndarray | float = 1.0,
) -> np.ndarray:
    """The double differences' covariance ``(M, M)`` (m^2, :func:`.dd.covariance`)."""
    return dd.covariance(
        lay.D, dd.sd_variance(lay, el_rover_rad, el_base_rad, a_m, b_m, freq_scale)
    )


def position_rows(
    pg: PairGeometry,
    lay: DdLayout,
    n: int,
    rover_cols: Sequence[int] | np.ndarray,
    base_cols: Sequence[int] | np.ndarray | None = None,
    M: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(H (M, n), cols)``: the rows' partials on the rover's position columns and, when
    given, the base's error states through ``M`` (module docstring)."""
    H = np.zeros((lay.n_rows, n))
    H_r, H_b = jacobian(pg, lay)
    rover_cols = np.asarray(rover_cols, dtype=np.int64)
    H[:, rover_cols] = H_r
    cols = [rover_cols]
    if base_cols is not None and M is not None:
        base_cols = np.asarray(base_cols, dtype=np.int64)
        H[:, base_cols] += -H_b @ np.asarray(M, dtype=float)
        cols.append(base_cols)
    return H, np.unique(np.concatenate(cols))


def rows(
    pg: PairGeometry,
    lay: DdLayout,
    es,
    rover_cols: Sequence[int] | np.ndarray,
    base_cols: Sequence[int] | np.ndarray | None = None,
    M: np.ndarray | None = None,
    bias_terms: Sequence[BiasTerm] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """``(H (M, es.n), cols)`` on the error state ``es`` (module docstring), with the
    ``bias_terms``' per-signal states (:data:`~.dd.BiasTerm`: a receiver's multipath)."""
    H, cols = position_rows(pg, lay, es.n, rover_cols, base_cols, M)
    if not bias_terms:
        return H, cols
    Bt, c_b = dd.bias_rows(lay, es, bias_terms)
    return H + Bt, np.unique(np.concatenate((cols, c_b)))


def true_base(
    base_pos_ecef_m: np.ndarray,
    x: np.ndarray,
    base_cols: Sequence[int] | np.ndarray | None,
    M: np.ndarray | None,
) -> np.ndarray:
    """The base position the states say: ``b - M x_b`` (``b`` itself without states)."""
    b = np.asarray(base_pos_ecef_m, dtype=float)
    if base_cols is None or M is None:
        return b
    return b - np.asarray(M, dtype=float) @ np.asarray(x, dtype=float)[np.asarray(base_cols)]


def predict_state(
    sat_pos_rover_ecef_m: np.ndarray,
    sat_pos_base_ecef_m: np.ndarray,
    sat_clock_rover_m: np.ndarray,
    sat_clock_base_m: np.ndarray,
    lay: DdLayout,
    rover_pos_ecef_m: np.ndarray,
    base_pos_ecef_m: np.ndarray,
    x: np.ndarray,
    base_cols: Sequence[int] | np.ndarray | None = None,
    M: np.ndarray | None = None,
    es=None,
    bias_terms: Sequence[BiasTerm] = (),
    rel_humidity: float | None = None,
) -> np.ndarray:
    """The double differences predicted from a whole nominal state (rover position, base
    report and the states ``x``, the ``bias_terms``' states of ``es`` among them): what
    :func:`rows` differentiates."""
    base = true_base(base_pos_ecef_m, x, base_cols, M)
    pg = geometry(sat_pos_rover_ecef_m, sat_pos_base_ecef_m, rover_pos_ecef_m, base, rel_humidity)
    bias = dd.signal_bias(lay, es, x, bias_terms) if bias_terms else 0.0
    return predict(pg, lay, sat_clock_rover_m, sat_clock_base_m, bias)
