"""Double-differenced carrier phase, in metres, with single-difference ambiguity states.

The phase of each receiver follows :mod:`coopnav_mav.core.models.carrier`; its single
difference on signal ``s`` (satellite ``i``, frequency ``f``) is that of the code
(:mod:`.dd_pseudorange`: ranges, satellite clocks, troposphere) plus ``lambda_s N_s``, and
the double differences are ``DD = D SD`` (:mod:`.dd`)::

    DD_k = D_k (SD_geom + lambda * N)        (metres)

``N_s`` is the **single-difference ambiguity** of the signal in cycles (rover minus base:
an integer plus the two receivers' constant phase offsets, which the double difference
cancels), one state per signal, key ``(sat_id, "sdamb_" + freq)`` (:func:`amb_key`).  Their
double differences ``N_other - N_ref`` are the integers :mod:`.ambiguity` fixes.  Carrying
single differences (RTKLIB's choice) keeps the states when the reference satellite changes;
the integer is in the combination, never in one state.

Partials: the code's on the positions, ``D_k lambda`` on the ambiguity states (:func:`rows`).
Noise: RTKLIB's defaults ``a = b = 3 mm`` per receiver (:func:`noise`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopnav_mav.core.rtk import dd, dd_pseudorange
from coopnav_mav.core.rtk.dd import BiasTerm, DdLayout
from coopnav_mav.core.rtk.dd_pseudorange import PairGeometry

PHASE_SIGMA_A_M = 0.003
"""Phase noise of one receiver, ``sigma^2 = a^2 + b^2 / sin^2(el)`` (RTKLIB's defaults)."""
PHASE_SIGMA_B_M = 0.003
AMB_KIND = "sdamb"


def amb_key(sat_id: str, freq: str) -> tuple[str, str]:
    """The state key of a single-difference ambiguity (cycles)."""
    return (sat_id, f"{AMB_KIND}_{freq}")


def amb_keys(lay: DdLayout) -> list[tuple[str, str]]:
    """Per signal of the layout, its ambiguity's key."""
    return lay.signal_keys(AMB_KIND)


def predict(
    pg: PairGeometry,
    lay: DdLayout,
    sat_clock_rover_m: np.ndarray,
    sat_clock_base_m: np.ndarray,
    wavelength_m: np.ndarray,
    sd_amb_cycles: np.ndarray,
    sd_bias_m: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Predicted double differences ``(M,)`` in metres; ``wavelength_m``,
    ``sd_amb_cycles`` and the single differences' other terms ``sd_bias_m`` (m:
    :func:`~.dd.signal_bias`) per signal ``(S,)``."""
    sd = dd_pseudorange.single_difference(pg, sat_clock_rover_m, sat_clock_base_m)[lay.sat]
    amb = np.asarray(wavelength_m, float) * np.asarray(sd_amb_cycles, float)
    return lay.D @ (sd + amb + sd_bias_m)


def noise(
    lay: DdLayout,
    el_rover_rad: np.ndarray,
    el_base_rad: np.ndarray,
    a_m: float = PHASE_SIGMA_A_M,
    b_m: float = PHASE_SIGMA_B_M,
    freq_scale: np.ndarray | float = 1.0,
) -> np.ndarray:
    """The double differences' covariance ``(M, M)`` (m^2): the code's model with the
    phase's sigmas."""
    return dd_pseudorange.noise(lay, el_rover_rad, el_base_rad, a_m, b_m, freq_scale)


def ambiguity_rows(lay: DdLayout, es, wavelength_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A (M, es.n), cols)``: ``D lambda`` on each signal's ambiguity state (absent states
    get no column)."""
    return dd.signal_rows(lay, es, amb_keys(lay), wavelength_m)


def rows(
    pg: PairGeometry,
    lay: DdLayout,
    es,
    wavelength_m: np.ndarray,
    rover_cols: Sequence[int] | np.ndarray,
    base_cols: Sequence[int] | np.ndarray | None = None,
    M: np.ndarray | None = None,
    bias_terms: Sequence[BiasTerm] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """``(H (M, es.n), cols)``: positions as the code, plus the ambiguity states and the
    ``bias_terms`` (:data:`~.dd.BiasTerm`: per-signal states such as phase multipath)."""
    H, c_pos = dd_pseudorange.position_rows(pg, lay, es.n, rover_cols, base_cols, M)
    A, c_amb = ambiguity_rows(lay, es, wavelength_m)
    Bt, c_b = dd.bias_rows(lay, es, bias_terms)
    return H + A + Bt, np.unique(np.concatenate((c_pos, c_amb, c_b)))


def predict_state(
    sat_pos_rover_ecef_m: np.ndarray,
    sat_pos_base_ecef_m: np.ndarray,
    sat_clock_rover_m: np.ndarray,
    sat_clock_base_m: np.ndarray,
    lay: DdLayout,
    wavelength_m: np.ndarray,
    rover_pos_ecef_m: np.ndarray,
    base_pos_ecef_m: np.ndarray,
    x: np.ndarray,
    es,
    base_cols: Sequence[int] | np.ndarray | None = None,
    M: np.ndarray | None = None,
    bias_terms: Sequence[BiasTerm] = (),
    rel_humidity: float | None = None,
) -> np.ndarray:
    """The double differences predicted from a whole nominal state (positions, the
    ambiguity nominals and the ``bias_terms``' states in ``x``; an absent state reads 0)."""
    base = dd_pseudorange.true_base(base_pos_ecef_m, x, base_cols, M)
    pg = dd_pseudorange.geometry(
        sat_pos_rover_ecef_m, sat_pos_base_ecef_m, rover_pos_ecef_m, base, rel_humidity
    )
    xe = np.append(np.asarray(x, dtype=float), 0.0)
    amb = xe[es.indices(amb_keys(lay))]
    bias = dd.signal_bias(lay, es, x, bias_terms)
    return predict(pg, lay, sat_clock_rover_m, sat_clock_base_m, wavelength_m, amb, bias)
