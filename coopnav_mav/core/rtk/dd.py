"""Between-receiver single and double differences: the operator and its covariance.

A *signal* is one satellite on one frequency.  The single difference of a signal is the
rover's observable minus the base's (metres for code, cycles or metres for phase): it
cancels the satellite's clock and, to the baseline's length over the satellite's range, its
orbit error and the atmosphere.  The double difference subtracts the single difference of a
*reference* signal of the same group (constellation and frequency) and cancels both
receivers' clocks:

    DD_k = SD_other(k) - SD_ref(k)        i.e.  DD = D SD,  D (M, S)

with ``D[k, other(k)] = 1`` and ``D[k, ref(k)] = -1``.  The reference of each group is its
highest satellite (the best signal), chosen at every epoch: with single-difference
ambiguity states (:mod:`.dd_carrier`) a change of reference needs no change of state.

Noise: a receiver's observable has the elevation-dependent variance
``sigma^2(el) = a^2 + b^2 / sin^2(el)`` (RTKLIB's model; :func:`elevation_variance`), the
single difference the sum of both receivers', and the double differences

    R_DD = D diag(var_SD) D^T

whose off-diagonal terms (the reference's variance, shared by its group) must be kept: a
DD vector is correlated (:func:`whiten` turns it into rows of independent unit noise for
an update that takes a diagonal ``R``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MIN_SIN_EL = 0.1
"""``sin(el)`` is floored here (about 6 deg) so that a satellite at the horizon has a large
but finite variance."""


@dataclass(frozen=True, slots=True, eq=False)
class DdLayout:
    """The signals of one epoch and their double-difference operator.

    Signals are ordered by frequency, then by satellite row; ``sat``/``freq`` give each
    signal's satellite row and frequency column in the epoch's ``(N, F)`` arrays."""

    sat_ids: tuple[str, ...]  # (N,) the epoch's satellites (rows)
    freqs: tuple[str, ...]  # (F,) frequency names (columns), e.g. ("L1", "L2")
    sat: np.ndarray  # (S,) satellite row of each signal
    freq: np.ndarray  # (S,) frequency column of each signal
    other: np.ndarray  # (M,) signal index of each row's non-reference signal
    ref: np.ndarray  # (M,) signal index of each row's reference signal
    D: np.ndarray  # (M, S)

    @property
    def n_rows(self) -> int:
        return int(self.other.size)

    @property
    def n_signals(self) -> int:
        return int(self.sat.size)

    def signal_keys(self, kind: str) -> list[tuple[str, str]]:
        """Per signal, the state key ``(sat_id, f"{kind}_{freq}")`` (e.g. ``("G05",
        "sdamb_L1")``)."""
        return [
            (self.sat_ids[i], f"{kind}_{self.freqs[f]}")
            for i, f in zip(self.sat, self.freq, strict=True)
        ]

    def row_sats(self) -> tuple[np.ndarray, np.ndarray]:
        """Per row, the satellite rows of its non-reference and its reference signal."""
        return self.sat[self.other], self.sat[self.ref]

    def gather(self, per_signal: np.ndarray) -> np.ndarray:
        """An ``(N, F)`` array's value at each signal, ``(S,)``."""
        return np.asarray(per_signal)[self.sat, self.freq]


def match_ids(have: Sequence[str], want: Sequence[str]) -> np.ndarray:
    """Index in ``have`` of each id of ``want`` (-1 where absent), by one sorted search."""
    a = np.asarray(have, dtype=str)
    w = np.asarray(want, dtype=str)
    if not a.size or not w.size:
        return np.full(w.size, -1, dtype=np.int64)
    order = np.argsort(a, kind="stable")
    pos = np.minimum(np.searchsorted(a[order], w), a.size - 1)
    return np.where(a[order][pos] == w, order[pos], -1).astype(np.int64)


def common_satellites(
    rover_ids: Sequence[str], base_ids: Sequence[str]
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """``(ids, i_rover, i_base)``: the satellites both receivers have, in the rover's order,
    and their rows in each receiver's arrays."""
    j = match_ids(base_ids, rover_ids)
    i_r = np.flatnonzero(j >= 0)
    return tuple(rover_ids[i] for i in i_r), i_r, j[i_r]


def single_difference(rover: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Rover minus base, row for row (NaN where either is missing)."""
    return np.asarray(rover, dtype=float) - np.asarray(base, dtype=float)


def elevation_variance(el_rad: np.ndarray, a_m: float, b_m: float) -> np.ndarray:
    """One receiver's observable variance ``a^2 + b^2 / sin^2(el)`` (units of ``a``, ``b``
    squared), ``sin(el)`` floored at :data:`MIN_SIN_EL`."""
    s = np.maximum(np.sin(np.asarray(el_rad, dtype=float)), MIN_SIN_EL)
    return a_m * a_m + (b_m * b_m) / (s * s)


def layout(
    sat_ids: Sequence[str],
    freqs: Sequence[str],
    valid: np.ndarray,
    el_rad: np.ndarray,
) -> DdLayout:
    """The double differences of the ``valid`` signals (``(N, F)`` bool: both receivers
    have this satellite on this frequency), with each group's (constellation, frequency)
    highest satellite by ``el_rad`` (N,) as its reference.  A group of one signal gives no
    row; its signal stays in the layout (with zero columns in ``D``)."""
    valid = np.asarray(valid, dtype=bool)
    n, nf = valid.shape
    el = np.asarray(el_rad, dtype=float)
    if el.shape != (n,) or len(sat_ids) != n or len(freqs) != nf:
        raise ValueError("sat_ids, el_rad and valid disagree on the number of satellites")
    freq, sat = np.nonzero(valid.T)  # ordered by frequency, then satellite
    s = sat.size
    system = np.array([sat_ids[i][0] for i in sat], dtype="U1") if s else np.zeros(0, "U1")
    group = np.char.add(system, freq.astype(str)) if s else np.zeros(0, "U1")
    # within each group, the highest satellite first (ties: the lower row)
    order = np.lexsort((sat, -el[sat], group))
    g_sorted = group[order]
    first = np.r_[True, g_sorted[1:] != g_sorted[:-1]] if s else np.zeros(0, bool)
    ref_of_sorted = order[np.maximum.accumulate(np.where(first, np.arange(s), 0))]
    is_other = ~first
    other = np.sort(order[is_other])
    ref_for = np.empty(s, dtype=np.int64)
    ref_for[order] = ref_of_sorted
    ref = ref_for[other]
    D = np.zeros((other.size, s))
    rows = np.arange(other.size)
    D[rows, other] = 1.0
    D[rows, ref] = -1.0
    for a in (sat, freq, other, ref, D):
        a.flags.writeable = False
    return DdLayout(tuple(sat_ids), tuple(freqs), sat, freq, other, ref, D)


def covariance(D: np.ndarray, var_sd: np.ndarray) -> np.ndarray:
    """``D diag(var_SD) D^T`` (module docstring)."""
    D = np.asarray(D, dtype=float)
    return (D * np.asarray(var_sd, dtype=float)) @ D.T


def sd_variance(
    lay: DdLayout,
    el_rover_rad: np.ndarray,
    el_base_rad: np.ndarray,
    a_m: float,
    b_m: float,
    freq_scale: np.ndarray | float = 1.0,
) -> np.ndarray:
    """Per signal ``(S,)``: the single difference's variance, each receiver's
    :func:`elevation_variance` at its own elevation, times ``freq_scale[f]^2`` (per
    frequency column; 1 by default)."""
    v = elevation_variance(el_rover_rad, a_m, b_m) + elevation_variance(el_base_rad, a_m, b_m)
    k = np.broadcast_to(np.asarray(freq_scale, dtype=float), (len(lay.freqs),))
    return v[lay.sat] * k[lay.freq] ** 2


BiasTerm = tuple[Sequence, np.ndarray]
"""Per-signal states entering the single differences: ``(keys (S,), coef (S,))``, signal
``s``'s single difference moved by ``coef[s] * x[keys[s]]`` (a receiver's multipath, say;
an absent state adds nothing)."""


def signal_rows(
    lay: DdLayout, es, keys: Sequence, coef: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """``(A (M, es.n), cols)``: ``D coef`` on each signal's state ``keys[s]`` of the error
    state ``es`` (a signal whose state is absent gets no column; each signal its own)."""
    A = np.zeros((lay.n_rows, es.n))
    idx = es.indices(keys)
    ok = idx >= 0
    c = np.broadcast_to(np.asarray(coef, dtype=float), idx.shape)
    A[:, idx[ok]] = lay.D[:, ok] * c[ok]
    return A, np.unique(idx[ok])


def signal_bias(lay: DdLayout, es, x: np.ndarray, terms: Sequence[BiasTerm]) -> np.ndarray:
    """``(S,)``: the single differences' shift by the :data:`BiasTerm` entries at the nominal
    state ``x`` (0 where a state is absent)."""
    xe = np.append(np.asarray(x, dtype=float), 0.0)
    out = np.zeros(lay.n_signals)
    for keys, coef in terms:
        out += np.asarray(coef, dtype=float) * xe[es.indices(keys)]
    return out


def bias_rows(lay: DdLayout, es, terms: Sequence[BiasTerm]) -> tuple[np.ndarray, np.ndarray]:
    """``(A (M, es.n), cols)``: the rows of every :data:`BiasTerm` (:func:`signal_rows`)."""
    A = np.zeros((lay.n_rows, es.n))
    cols = [np.zeros(0, np.int64)]
    for keys, coef in terms:
        a, c = signal_rows(lay, es, keys, coef)
        A += a
        cols.append(c)
    return A, np.unique(np.concatenate(cols))


def whiten(H: np.ndarray, y: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(L^-1 H, L^-1 y)`` with ``R = L L^T`` (Cholesky): rows of unit, independent noise,
    for an update that takes a diagonal noise (:func:`coopnav_mav.core.ekf.joseph_update`
    with ``r = 1``).  The result is the same as fusing ``(H, y, R)`` with the full ``R``."""
    L = np.linalg.cholesky(np.asarray(R, dtype=float))
    return np.linalg.solve(L, H), np.linalg.solve(L, y)
