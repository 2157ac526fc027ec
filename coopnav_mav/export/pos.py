"""RTKLIB's ``.pos`` solution files, ECEF: what RTKLIB's own readers (``pos2kml``,
``rtkplot``) and scripts written for its solutions read.

The layout is RTKLIB 2.4.3's ``out-solformat = xyz`` solution file (``solution.c``:
``outsolheads`` / ``outecef``): ``%`` header lines, then per epoch the GPST time
``yyyy/mm/dd hh:mm:ss.sss``, ``x y z`` (m, 14.4f), ``Q`` (1 fix ... 5 single), the number of
satellites, six standard deviations (``sdx sdy sdz`` and the signed square roots of the
covariances ``sdxy sdyz sdzx``, m; zero when unknown), age and ratio.  Written by hand
because RTKLIB is a comparator here, never a dependency: a test reads our files back with
its ``pos2kml``.
"""

from __future__ import annotations

from typing import TextIO

import numpy as np

from coopnav_mav.core.gnss_time import datetime_from_gps_s

COLUMNS = (
    "%  GPST                  " + " ".join(
        f"{c:>14s}" for c in ("x-ecef(m)", "y-ecef(m)", "z-ecef(m)")
    ) + f" {'Q':>3s} {'ns':>3s} " + " ".join(
        f"{c:>8s}" for c in ("sdx(m)", "sdy(m)", "sdz(m)", "sdxy(m)", "sdyz(m)", "sdzx(m)")
    ) + f" {'age(s)':>6s} {'ratio':>6s}"
)  # fmt: skip
LEGEND = "% (x/y/z-ecef=WGS84,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)"
Q_FIX = 1
"""RTKLIB's quality flag of a fixed solution (a simulation's truth is written as one)."""
Q_SINGLE = 5
"""RTKLIB's quality flag of a single-receiver solution (the companion's estimate)."""


def gpst_ms(t_gps_s: float) -> str:
    """``yyyy/mm/dd hh:mm:ss.sss`` (GPS calendar) of a GPS time, rounded to the ms."""
    ms = round(float(t_gps_s) * 1000.0)
    sec, rest = divmod(ms, 1000)
    d = datetime_from_gps_s(sec)
    return f"{d:%Y/%m/%d %H:%M:%S}.{rest:03d}"


def sd6(cov_ecef_m2: np.ndarray | None) -> tuple[float, ...]:
    """RTKLIB's six standard-deviation columns of an ECEF covariance (3, 3): ``sqrt`` of the
    variances, and of the covariances' magnitudes with their signs (``solution.c``'s
    ``sqvar``); zeros when it is None or not finite."""
    if cov_ecef_m2 is None:
        return (0.0,) * 6
    P = np.asarray(cov_ecef_m2, dtype=float)
    if not np.isfinite(P).all():
        return (0.0,) * 6
    v = (P[0, 0], P[1, 1], P[2, 2], P[0, 1], P[1, 2], P[2, 0])
    return tuple(float(np.sign(x) * np.sqrt(abs(x))) for x in v)


class PosWriter:
    """Writes one receiver's ``.pos`` file to an open text stream (the header first):
    ``program`` and ``receiver`` name what made it and whose positions it holds."""

    def __init__(self, fh: TextIO, program: str, receiver: str, comments: tuple[str, ...] = ()):
        self.fh = fh
        head = [f"% program   : {program}", f"% receiver  : {receiver}",
                *(f"% {c}" for c in comments), "%", LEGEND, COLUMNS]  # fmt: skip
        fh.write("\n".join(head) + "\n")

    def write(
        self,
        t_gps_s: float,
        pos_ecef_m: np.ndarray,
        n_sats: int,
        *,
        q: int = Q_FIX,
        cov_ecef_m2: np.ndarray | None = None,
    ) -> None:
        x, y, z = (float(v) for v in pos_ecef_m)
        sds = " ".join(f"{v:8.4f}" for v in sd6(cov_ecef_m2))
        self.fh.write(
            f"{gpst_ms(t_gps_s)} {x:14.4f} {y:14.4f} {z:14.4f} {q:3d} {n_sats:3d} "
            f"{sds} {0.0:6.2f} {0.0:6.1f}\n"
        )
