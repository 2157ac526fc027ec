"""The tracks a run's exports share: each vehicle's positions (the UAV's estimate and
truth, the UGV's reported position and truth) in ECEF and geodetic coordinates, with the
epochs at which each is known.  Computed once from the record's ENU arrays (every ENU
array of a :class:`~coopnav_mav.core.runrecord.RunRecord` is about its ``frame``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.runrecord import RunRecord


@dataclass(frozen=True, slots=True, eq=False)
class Track:
    """One vehicle's positions: ``name`` (``uav``, ``ugv``), ``what`` (``estimate``,
    ``reported``, ``truth``), at the epochs ``ok`` (K,) of the record; ``pos_ecef_m`` (N, 3)
    and ``lat_deg``, ``lon_deg``, ``h_m`` (N,) at those epochs, ``t_gps_s`` (N,);
    ``cov_ecef_m2`` (N, 3, 3) and ``cov_enu_m2`` (the covariance in the ENU frame *at the
    position*, as a NavSolution carries it) when the track has one."""

    name: str
    what: str
    ok: np.ndarray
    t_gps_s: np.ndarray
    pos_ecef_m: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_m: np.ndarray
    cov_ecef_m2: np.ndarray | None = None
    cov_enu_m2: np.ndarray | None = None

    @property
    def topic(self) -> str:
        return f"/{self.name}/{self.what}"

    @property
    def n(self) -> int:
        return len(self.t_gps_s)


def _track(rec: RunRecord, name: str, what: str, pos_enu_m: np.ndarray, ecef=None, cov=None):
    ok = np.isfinite(pos_enu_m).all(axis=1)
    if ecef is None:
        ecef = np.full((rec.n_epochs, 3), np.nan)
        if ok.any():
            ecef[ok] = rec.frame.enu2ecef(pos_enu_m[ok])
    ok &= np.isfinite(ecef).all(axis=1)
    p = ecef[ok]
    lat, lon, h = (np.atleast_1d(np.asarray(v, float)) for v in ecef2lla(p)) if len(p) else (
        np.zeros(0), np.zeros(0), np.zeros(0))  # fmt: skip
    cov_ecef = None
    if cov is not None:
        # the solution's covariance is in the ENU frame at its own position: R P R^T
        R = np.array([R_enu2ecef(a, b) for a, b in zip(lat, lon, strict=True)]).reshape(-1, 3, 3)
        cov_ecef = R @ cov[ok] @ np.transpose(R, (0, 2, 1))
    return Track(name, what, ok, rec.t_gps_s[ok], p, np.degrees(lat), np.degrees(lon), h,
                 cov_ecef, None if cov is None else cov[ok])  # fmt: skip


def tracks(rec: RunRecord) -> list[Track]:
    """The run's tracks, those with at least one position: the UAV's estimate (with its
    covariance), the UAV's truth, the UGV's reported position, the UGV's truth."""
    out = [
        _track(rec, "uav", "estimate", rec.pos_enu_m, ecef=np.asarray(rec.pos_ecef_m, float),
               cov=np.asarray(rec.pos_cov_enu_m2, float)),
        _track(rec, "uav", "truth", rec.truth_pos_enu_m),
        _track(rec, "ugv", "reported", rec.ugv_pos_enu_m),
        _track(rec, "ugv", "truth", rec.ugv_truth_enu_m),
    ]  # fmt: skip
    return [t for t in out if t.n]
