"""One receiver's observables for relative positioning, on one or two frequencies.

:class:`RtkEpoch` is a struct of arrays, one row a satellite and one column a frequency
(``FREQS``: GPS L1 and L2): code in metres, phase in cycles, Doppler in Hz, a lost-lock flag,
the satellites' broadcast positions and clocks at *this receiver's* transmit instants (two
receivers see a satellite at instants milliseconds apart, metres along its orbit), and the
receiver's own fix.  No ionosphere or troposphere is removed: the double differences
cancel them (:mod:`.dd_pseudorange`).

Built from

* a RINEX epoch (:func:`from_rinex`): its :class:`~coopnav_mav.core.obs_prep.PreparedEpoch`
  (made with ``iono=False``) supplies the satellites kept, their orbits and clocks at the
  transmit time, the L1 code and the standalone fix; the raw epoch the L2 code and both
  phases with their own LLI; the preparer's slip flag (flag-6 records, power failure, a
  gap) is added to both frequencies;
* a :class:`~coopnav_mav.core.types.GnssEpoch` (:func:`from_gnss`): as a vehicle's raw
  GNSS arrives on its link, the second band when the receiver tracks one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.obs_prep import (
    GPS_CODE_L1_SINGLE,
    GPS_CODE_L2,
    GPS_DOPPLER_L1,
    GPS_PHASE_L1,
    GPS_PHASE_L2,
    LAMBDA_L1_M,
    LAMBDA_L2_M,
    PreparedEpoch,
)
from coopnav_mav.core.obs_prep import _first_finite as first_finite
from coopnav_mav.core.rinex_obs import ObsEpoch
from coopnav_mav.core.rtk import dd, slips
from coopnav_mav.core.types import GnssEpoch, StandaloneFix

FREQS = ("L1", "L2")
WAVELENGTH_M = {"L1": LAMBDA_L1_M, "L2": LAMBDA_L2_M}
GPS_DOPPLER_L2 = ("D2W", "D2", "D2P", "D2L", "D2S", "D2X", "D2C")


@dataclass(frozen=True, slots=True, eq=False)
class RtkEpoch:
    """One receiver's observables at one epoch (module docstring); NaN where missing."""

    t_gps_s: float  # true reception time (GnssEpoch's convention)
    sat_ids: tuple[str, ...]  # (N,)
    freqs: tuple[str, ...]  # (F,)
    code_m: np.ndarray  # (N, F)
    phase_cycles: np.ndarray  # (N, F)
    doppler_hz: np.ndarray  # (N, F)
    lost_lock: np.ndarray  # (N, F) bool: lock lost since the receiver's previous epoch
    wavelength_m: np.ndarray  # (N, F)
    sat_pos_ecef_m: np.ndarray  # (N, 3) at this receiver's transmit time, its ECEF frame
    sat_clock_m: np.ndarray  # (N,) c * satellite clock offset
    fix: StandaloneFix | None = None

    @property
    def n(self) -> int:
        return len(self.sat_ids)


def _pick(ep: ObsEpoch, names) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the first of ``names`` with a value, and its LLI lost-lock bit."""
    v, col = first_finite(ep, names)
    lli = ep.lli[np.arange(ep.n), np.maximum(col, 0)]
    return v, (col >= 0) & slips.lli_slips(lli)


def from_rinex(prepared: PreparedEpoch, raw: ObsEpoch) -> RtkEpoch:
    """Dual-frequency observables of the prepared epoch's satellites (module docstring)."""
    g = prepared.gnss
    rows = dd.match_ids(raw.sat_ids, g.sat_ids)  # all present: the preparer kept a subset
    sub = ObsEpoch(
        raw.t_gps_s, raw.flag, g.sat_ids, raw.obs_types,
        raw.values[rows], raw.lli[rows], raw.ssi[rows],
    )  # fmt: skip
    l1, lli1 = _pick(sub, GPS_PHASE_L1)
    l2, lli2 = _pick(sub, GPS_PHASE_L2)
    c1, _ = first_finite(sub, GPS_CODE_L1_SINGLE)
    c2, _ = first_finite(sub, GPS_CODE_L2)
    d1, _ = first_finite(sub, GPS_DOPPLER_L1)
    d2, _ = first_finite(sub, GPS_DOPPLER_L2)
    # the preparer's other reasons (flag-6 record, power failure, gap) hold for both
    other = np.asarray(g.slip, dtype=bool) & ~lli1
    n = g.n
    lam = np.tile([WAVELENGTH_M[f] for f in FREQS], (n, 1))
    return RtkEpoch(
        t_gps_s=g.t_gps_s,
        sat_ids=g.sat_ids,
        freqs=FREQS,
        code_m=np.column_stack((c1, c2)) if n else np.zeros((0, 2)),
        phase_cycles=np.column_stack((l1, l2)) if n else np.zeros((0, 2)),
        doppler_hz=np.column_stack((d1, d2)) if n else np.zeros((0, 2)),
        lost_lock=np.column_stack((lli1 | other, lli2 | other)) if n else np.zeros((0, 2), bool),
        wavelength_m=lam,
        sat_pos_ecef_m=np.asarray(g.sat_pos_ecef_m, dtype=float).reshape(n, 3),
        sat_clock_m=np.asarray(g.sat_clock_m, dtype=float),
        fix=prepared.fix,
    )


def from_gnss(gnss: GnssEpoch, fix: StandaloneFix | None = None) -> RtkEpoch:
    """A vehicle's raw GNSS as it arrives on its link: the first band, and the second
    (``FREQS[1]``, the epoch's ``*_f2*`` arrays) when the receiver tracks one.  A signal has
    lost lock when the receiver says its phase was not tracked continuously since the
    previous epoch (``lock`` False) or flags a slip."""
    n = gnss.n
    col = lambda a: np.asarray(a, dtype=float).reshape(n)  # noqa: E731
    lost = lambda lock, slip: ~np.asarray(lock, bool).reshape(n) | np.asarray(slip, bool).reshape(n)  # noqa: E731
    code = [col(gnss.pseudorange_m)]
    phase = [col(gnss.carrier_cycles)]
    dop = [col(gnss.doppler_hz)]
    lost_lock = [lost(gnss.lock, gnss.slip)]
    lam = [col(gnss.wavelength_m)]
    if gnss.dual_frequency:
        lam2 = col(gnss.wavelength_f2_m)
        has2 = np.isfinite(lam2) & (lam2 > 0)  # a satellite without the band: NaN throughout
        nan = lambda a: np.where(has2, col(a), np.nan)  # noqa: E731
        code.append(nan(gnss.pseudorange_f2_m))
        phase.append(nan(gnss.carrier_f2_cycles))
        dop.append(nan(gnss.doppler_f2_hz))
        lost_lock.append(lost(gnss.lock_f2, gnss.slip_f2) & has2)
        lam.append(np.where(has2, lam2, np.nan))
    stack = lambda cols: np.column_stack(cols) if n else np.zeros((0, len(cols)))  # noqa: E731
    return RtkEpoch(
        t_gps_s=gnss.t_gps_s,
        sat_ids=gnss.sat_ids,
        freqs=FREQS[: len(code)],
        code_m=stack(code),
        phase_cycles=stack(phase),
        doppler_hz=stack(dop),
        lost_lock=stack(lost_lock).astype(bool),
        wavelength_m=stack(lam),
        sat_pos_ecef_m=np.asarray(gnss.sat_pos_ecef_m, dtype=float).reshape(n, 3),
        sat_clock_m=np.asarray(gnss.sat_clock_m, dtype=float),
        fix=fix,
    )
