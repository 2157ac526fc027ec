"""Cycle-slip detection for one receiver, three independent tests (each vectorised over
satellites; arrays ``(N,)`` or ``(N, F)``, one row a satellite, one column a frequency):

* :func:`lli_slips`: the receiver's own loss-of-lock indicator (RINEX LLI bit 0).
* :func:`geometry_free_slips` (dual frequency): the geometry-free combination
  ``GF = lambda_1 phi_1 - lambda_2 phi_2`` (metres) holds only the ionosphere's (slow)
  change and the two ambiguities: ``GF = -(1 - f1^2/f2^2) I_1 + lambda_1 N_1 - lambda_2 N_2``.
  Geometry, clocks and troposphere cancel; a slip moves it by ``lambda_1 dN_1 -
  lambda_2 dN_2``, 19 cm for one L1 cycle.  A jump from the previous epoch beyond
  :data:`GF_SLIP_M` (RTKLIB's default ``slipthres``, 5 cm) is a slip on both frequencies
  (the combination cannot tell which).  Blind to the rare pairs with
  ``lambda_1 dN_1 = lambda_2 dN_2`` (9 and 7 cycles: 3 mm), which the others catch.
* :func:`doppler_slips`: the phase change over ``dt`` against the Doppler's prediction,
  ``dphi = -(D_now + D_prev) / 2 dt`` (RINEX: the phase runs like the range, the Doppler is
  positive when the satellite approaches).  A receiver clock jump or drift moves every
  satellite's residual alike: the median is removed.  The trapezoid's error grows with the
  cube of ``dt``, so the threshold is :data:`DOPPLER_SLIP_CYCLES` plus
  :data:`DOPPLER_SLIP_CYCLES_PER_S` per second of interval: a test for high rates (a UAV
  at 1-10 Hz); at 30 s it only catches slips of tens of cycles.

A missing value (NaN) never declares a slip: the caller treats a lost signal as lost lock.

:class:`SlipDetector` runs the three on one receiver's epochs in turn (it keeps what the
tests need of the previous epoch), for the RTK filter of a fixed base and the navigator's
differential fusion alike.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.rtk.dd import match_ids

LLI_LOST_LOCK = 1
"""RINEX LLI bit 0: lost lock between the previous and this observation."""
GF_SLIP_M = 0.05
"""A geometry-free jump beyond this (metres) is a slip (RTKLIB's default)."""
DOPPLER_SLIP_CYCLES = 1.0
"""A Doppler-predicted phase change missed by more than this (cycles, plus the next term)."""
DOPPLER_SLIP_CYCLES_PER_S = 0.5
"""...plus this many cycles per second of interval (the trapezoid's error and the
Doppler's own noise, a few cHz, integrated)."""
MIN_SATS_FOR_MEDIAN = 3  # with fewer, a clock term cannot be told from a slip


def lli_slips(lli: np.ndarray) -> np.ndarray:
    """Bool array of the same shape: LLI bit 0 set."""
    return (np.asarray(lli).astype(np.int64) & LLI_LOST_LOCK) != 0


def geometry_free_m(phase_cycles: np.ndarray, wavelength_m: np.ndarray) -> np.ndarray:
    """``lambda_1 phi_1 - lambda_2 phi_2`` (N,) from ``(N, 2)`` phases and wavelengths
    (``(2,)`` or ``(N, 2)``), NaN where either phase is missing."""
    p = np.asarray(phase_cycles, dtype=float) * np.asarray(wavelength_m, dtype=float)
    return p[:, 0] - p[:, 1]


def geometry_free_slips(
    gf_now_m: np.ndarray, gf_prev_m: np.ndarray, threshold_m: float = GF_SLIP_M
) -> np.ndarray:
    """``(N,)`` bool: the geometry-free combination jumped by more than ``threshold_m``."""
    d = np.asarray(gf_now_m, dtype=float) - np.asarray(gf_prev_m, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.abs(d) > threshold_m


def doppler_residual_cycles(
    phase_now_cycles: np.ndarray,
    phase_prev_cycles: np.ndarray,
    doppler_now_hz: np.ndarray,
    doppler_prev_hz: np.ndarray,
    dt_s: float,
) -> np.ndarray:
    """Phase change minus the Doppler's prediction, median over satellites removed per
    frequency column (NaN where an input is missing, all NaN with fewer than
    :data:`MIN_SATS_FOR_MEDIAN` satellites)."""
    dphi = np.asarray(phase_now_cycles, float) - np.asarray(phase_prev_cycles, float)
    pred = -0.5 * (np.asarray(doppler_now_hz, float) + np.asarray(doppler_prev_hz, float)) * dt_s
    r = dphi - pred
    ok = np.isfinite(r)
    enough = np.sum(ok, axis=0) >= MIN_SATS_FOR_MEDIAN
    # per frequency column (one or two): np.median of the finite values, several times
    # faster than np.nanmedian's masked path at a few satellites
    cols = r.reshape(r.shape[0], -1).T
    okc = ok.reshape(ok.shape[0], -1).T
    med = np.array([np.median(c[k]) if k.sum() >= MIN_SATS_FOR_MEDIAN else 0.0
                    for c, k in zip(cols, okc, strict=True)]).reshape(r.shape[1:])  # fmt: skip
    return np.where(enough, r - med, np.nan)


def doppler_slips(
    phase_now_cycles: np.ndarray,
    phase_prev_cycles: np.ndarray,
    doppler_now_hz: np.ndarray,
    doppler_prev_hz: np.ndarray,
    dt_s: float,
    threshold_cycles: float | None = None,
) -> np.ndarray:
    """Bool array like the phases: the Doppler test of the module docstring (threshold by
    default ``DOPPLER_SLIP_CYCLES + DOPPLER_SLIP_CYCLES_PER_S * dt``)."""
    r = doppler_residual_cycles(
        phase_now_cycles, phase_prev_cycles, doppler_now_hz, doppler_prev_hz, dt_s
    )
    if threshold_cycles is None:
        threshold_cycles = DOPPLER_SLIP_CYCLES + DOPPLER_SLIP_CYCLES_PER_S * abs(dt_s)
    with np.errstate(invalid="ignore"):
        return np.abs(r) > threshold_cycles


@dataclass(frozen=True, slots=True, eq=False)
class _Previous:
    """What the tests keep of a receiver's previous epoch."""

    sat_ids: tuple[str, ...]
    gf_m: np.ndarray  # (N,) geometry-free combination (NaN on one frequency)
    phase_cycles: np.ndarray  # (N, F)
    doppler_hz: np.ndarray  # (N, F)


class SlipDetector:
    """The three tests on one receiver's successive :class:`~.observables.RtkEpoch` epochs:
    :meth:`step` gives the slips of the rows asked for and remembers the epoch.  Counts
    (``counters``, over the rows asked for): ``slip_lli`` (the receiver's flag on a signal
    the previous epoch had), ``slip_gf`` and ``slip_doppler`` (signals only that test
    caught)."""

    def __init__(self, gf_threshold_m: float = GF_SLIP_M) -> None:
        self.gf_threshold_m = gf_threshold_m
        self.counters: Counter[str] = Counter()
        self._prev: _Previous | None = None

    def reset(self) -> None:
        self._prev = None

    def step(self, ep, rows: np.ndarray, dt_s: float) -> np.ndarray:
        """``(len(rows), F)`` bool: the slips of the epoch's ``rows`` since the previous
        epoch (``dt_s`` before), by any of the three tests; a satellite the previous epoch
        did not have is tested by its flag only (the caller gives it a new ambiguity)."""
        prev = self._prev
        nf = len(ep.freqs)
        out = ep.lost_lock[rows].copy()
        cnt = self.counters
        gf_all = (
            geometry_free_m(ep.phase_cycles[:, :2], ep.wavelength_m[:, :2])
            if nf >= 2
            else np.full(ep.n, np.nan)
        )
        if prev is not None:
            j = match_ids(prev.sat_ids, [ep.sat_ids[i] for i in rows])
            seen = j >= 0
            jj = np.maximum(j, 0)
            # a satellite just acquired has lost lock too: a new signal, not a slip
            cnt["slip_lli"] += int(np.count_nonzero(out & seen[:, None]))
            if nf >= 2:
                gf_prev = np.where(seen, prev.gf_m[jj], np.nan)
                jump = geometry_free_slips(gf_all[rows], gf_prev, self.gf_threshold_m)
                cnt["slip_gf"] += int(np.count_nonzero(jump & ~out.any(axis=1)))
                out |= jump[:, None]
            dop = ep.doppler_hz[rows]
            if dt_s > 0 and np.any(np.isfinite(dop)) and prev.phase_cycles.shape[1] == nf:
                pp = np.where(seen[:, None], prev.phase_cycles[jj], np.nan)
                dp = np.where(seen[:, None], prev.doppler_hz[jj], np.nan)
                jump = doppler_slips(ep.phase_cycles[rows], pp, dop, dp, dt_s)
                cnt["slip_doppler"] += int(np.count_nonzero(jump & ~out))
                out |= jump
        self._prev = _Previous(ep.sat_ids, gf_all, ep.phase_cycles, ep.doppler_hz)
        return out
