"""Each receiver's true antenna position per epoch in RTKLIB's ``.pos`` format, ECEF
(``truth_uav.pos``, ``truth_ugv.pos``), through the writer of the companion's own exports
(:mod:`coopnav_mav.export.pos`: RTKLIB 2.4.3's ``out-solformat = xyz`` layout).

Each line is flagged ``Q`` 1 with zero standard deviations (the truth), with the number of
satellites the receiver tracked.  Times are true GPS time -- the instant each epoch's
observables refer to -- which is also the time RTKLIB gives its solutions
(``tag - dt_rx``), so the two files line up line by line (to RTKLIB's millisecond print).
"""

from __future__ import annotations

from typing import TextIO

import numpy as np

from coopnav_mav.export.pos import COLUMNS, LEGEND, Q_FIX, gpst_ms
from coopnav_mav.export.pos import PosWriter as _Writer

__all__ = ["COLUMNS", "LEGEND", "Q_TRUTH", "PosWriter", "gpst_ms"]

Q_TRUTH = Q_FIX


class PosWriter(_Writer):
    """Writes one receiver's truth ``.pos`` file to an open text stream (header first)."""

    def __init__(self, fh: TextIO, vehicle: str, comments: tuple[str, ...] = ()):
        super().__init__(fh, "coopnav-sim (simulation truth, not a solution)",
                         f"{vehicle} (true antenna position)", comments)  # fmt: skip

    def write(self, t_gps_s: float, pos_ecef_m: np.ndarray, n_sats: int) -> None:
        super().write(t_gps_s, pos_ecef_m, n_sats, q=Q_TRUTH)
