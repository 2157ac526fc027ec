"""What the navigator reports: :class:`NavSnapshot`, a copy of the filter's state and
diagnostics that a planner, an app or a dashboard reads (:func:`snapshot_of`, through
:meth:`coopnav_mav.core.navigator.Navigator.snapshot`).

The augmented PDOP is the last epoch's satellites plus one range from the anchor (the UGV)
whose position the caller gives: the navigator holds no vehicle state of the UGV."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from coopnav_mav.core import dop, ins
from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.models import uwb_range
from coopnav_mav.core.nav.gnss import EpochDiag
from coopnav_mav.core.process import ATT, BA, BG, CLK, DRIFT, POS, TROPO, VEL


@dataclass(frozen=True, slots=True, eq=False)
class NavSnapshot:
    """What the planner, the app and the dashboard read (copies: safe to keep)."""

    t_gps_s: float
    pos_ecef_m: np.ndarray
    vel_ecef_mps: np.ndarray
    q_b2e_wxyz: np.ndarray
    P: np.ndarray  # full error-state covariance
    state_keys: tuple  # keys of the dynamic states, in P's order after the 18 core ones
    pos_cov_enu_m2: np.ndarray  # (3, 3) at the current position
    lat_rad: float
    lon_rad: float
    h_m: float
    clock_bias_m: float
    clock_drift_mps: float
    tropo_zenith_m: float  # correction to the model's zenith delay
    accel_bias_mps2: np.ndarray
    gyro_bias_rps: np.ndarray
    pdop_gnss: float
    pdop_aug: float
    sats_used: tuple[str, ...]
    sats_gated: tuple[str, ...]
    sat_ids: tuple[str, ...]  # last epoch's satellites (rows of the arrays below)
    el_rad: np.ndarray
    az_rad: np.ndarray
    code_residual_m: np.ndarray  # prior innovations (NaN: not used)
    code_test_ratio: np.ndarray
    phase_residual_m: np.ndarray
    phase_test_ratio: np.ndarray
    uwb_range_m: float
    uwb_residual_m: float
    uwb_test_ratio: float
    counters: Mapping[str, int]
    health: Mapping[str, bool]
    # the running (most probable) hypothesis alone; the same as pos_ecef_m/pos_cov_enu_m2
    # but while the start-up is ambiguous (those are then the mixture's): what a planner
    # that needs one Gaussian plans for
    pos_mode_ecef_m: np.ndarray | None = None
    pos_cov_mode_enu_m2: np.ndarray | None = None
    # every live hypothesis: (position ECEF, position covariance ENU at it, weight), the
    # running one first -- what a keep-out that must hold for each of them reads
    hypotheses: tuple[tuple[np.ndarray, np.ndarray, float], ...] = ()

    @property
    def pos_mode(self) -> tuple[np.ndarray, np.ndarray]:
        """``(pos_ecef_m, pos_cov_enu_m2)`` of the running hypothesis alone."""
        if self.pos_mode_ecef_m is None or self.pos_cov_mode_enu_m2 is None:
            return self.pos_ecef_m, self.pos_cov_enu_m2
        return self.pos_mode_ecef_m, self.pos_cov_mode_enu_m2

    @property
    def pos_sigma_enu_m(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.pos_cov_enu_m2), 0.0))


UWB_ACTIVE_S = 5.0
"""A range fused this recently makes the health flag ``uwb_active``."""


def health_of(h, heading_guessed: bool, ambiguous: bool) -> Mapping[str, bool]:
    """The health flags of the running hypothesis ``h`` (None before start-up).
    ``predict_only``: the last GNSS epoch had no usable row -- without a GNSS receiver, no
    range was fused for ``UWB_ACTIVE_S``."""
    uwb_active = h is not None and h.fs.motion.t - h.uwb.t_used < UWB_ACTIVE_S
    return MappingProxyType(
        {
            "initialised": h is not None,
            "predict_only": h is None
            or (h.gnss.predict_only if h.fs.cfg.use_gnss else not uwb_active),
            "few_sats": h is not None and h.gnss.few_sats,
            "heading_guessed": heading_guessed,
            "uwb_active": uwb_active,
            "ambiguous": ambiguous,
        }
    )


def empty_snapshot(
    t_gps_s: float, counters: Mapping[str, int], health: Mapping[str, bool]
) -> NavSnapshot:
    """The snapshot before start-up: NaN state, infinite PDOPs, no satellites."""
    d = EpochDiag.empty()
    nan3 = np.full(3, np.nan)
    return NavSnapshot(
        t_gps_s=t_gps_s,
        pos_ecef_m=nan3, vel_ecef_mps=nan3.copy(), q_b2e_wxyz=np.full(4, np.nan),
        P=np.zeros((0, 0)), state_keys=(), pos_cov_enu_m2=np.full((3, 3), np.nan),
        lat_rad=math.nan, lon_rad=math.nan, h_m=math.nan,
        clock_bias_m=math.nan, clock_drift_mps=math.nan, tropo_zenith_m=math.nan,
        accel_bias_mps2=nan3.copy(), gyro_bias_rps=nan3.copy(),
        pdop_gnss=math.inf, pdop_aug=math.inf, sats_used=(), sats_gated=(),
        sat_ids=d.ids, el_rad=d.el, az_rad=d.az, code_residual_m=d.code_res,
        code_test_ratio=d.code_ratio, phase_residual_m=d.phase_res,
        phase_test_ratio=d.phase_ratio, uwb_range_m=math.nan, uwb_residual_m=math.nan,
        uwb_test_ratio=math.nan, counters=counters, health=health,
    )  # fmt: skip


def snapshot_of(
    h,
    report,
    ambiguous: bool,
    G: np.ndarray,
    anchor_pos_ecef_m: np.ndarray | None,
    counters: Mapping[str, int],
    health: Mapping[str, bool],
    hypotheses: tuple = (),
) -> NavSnapshot:
    """The snapshot of the running hypothesis ``h`` (:class:`~.hypotheses.Hypothesis`) with
    the reported solution ``report`` (:class:`~.hypotheses.Report`: the correction of its
    whole error state, the covariance, the running hypothesis alone), copied: every state
    it reports -- position, velocity, attitude, clock, troposphere, IMU biases -- is the
    nominal corrected by the report, so they are one Gaussian with ``P``; the PDOPs of the
    last epoch's geometry ``G`` (ENU), with a range to the anchor at ``anchor_pos_ecef_m``
    for the augmented one (the GNSS PDOP without an anchor); ``hypotheses``: each live
    one's (position, ECEF covariance, weight)."""
    dx, P = report.dx, report.P.copy()
    fs, g, w = h.fs, h.gnss, h.uwb
    es, motion = fs.es, fs.motion
    pos = motion.pos() + dx[POS]
    lat, lon, alt = (float(v) for v in ecef2lla(pos))
    R = R_enu2ecef(lat, lon)
    mode_pos = mode_cov = None
    if ambiguous:
        mode_pos = report.mode_pos.copy()
        R_m = R_enu2ecef(*(float(v) for v in ecef2lla(mode_pos)[:2]))
        mode_cov = R_m.T @ report.mode_P_pos @ R_m
    q = motion.quat()
    if np.all(np.isfinite(q)) and np.any(dx[ATT]):
        q = ins.quat_normalize(ins.quat_mul(ins.quat_from_rotvec(dx[ATT]), q))
    pd = dop.dops(G).pdop if G.shape[0] else math.inf
    pa = pd
    if anchor_pos_ecef_m is not None and np.all(np.isfinite(anchor_pos_ecef_m)):
        dv = pos - np.asarray(anchor_pos_ecef_m, dtype=float)
        nrm = float(np.linalg.norm(dv))
        if nrm > uwb_range.MIN_RANGE_M:
            pa = float(dop.augmented_pdop_batch(G, (dv / nrm @ R)[None, :])[0])
    d = g.diag
    return NavSnapshot(
        t_gps_s=motion.t,
        pos_ecef_m=pos,
        vel_ecef_mps=motion.vel() + dx[VEL],
        q_b2e_wxyz=np.asarray(q, dtype=float),
        P=P,
        state_keys=tuple(es.keys),
        pos_cov_enu_m2=R.T @ P[POS, POS] @ R,
        lat_rad=lat,
        lon_rad=lon,
        h_m=alt,
        clock_bias_m=float(es.x[CLK] + es.x[DRIFT] * motion.pending_dt + dx[CLK]),
        clock_drift_mps=float(es.x[DRIFT] + dx[DRIFT]),
        tropo_zenith_m=float(es.x[TROPO] + dx[TROPO]),
        accel_bias_mps2=motion.accel_bias_mps2 + dx[BA],
        gyro_bias_rps=motion.gyro_bias_rps + dx[BG],
        pdop_gnss=float(pd),
        pdop_aug=float(pa),
        sats_used=g.used_ids,
        sats_gated=g.gated_ids,
        sat_ids=d.ids,
        el_rad=d.el.copy(),
        az_rad=d.az.copy(),
        code_residual_m=d.code_res.copy(),
        code_test_ratio=d.code_ratio.copy(),
        phase_residual_m=d.phase_res.copy(),
        phase_test_ratio=d.phase_ratio.copy(),
        uwb_range_m=w.last_range_m,
        uwb_residual_m=w.residual_m,
        uwb_test_ratio=w.test_ratio,
        counters=counters,
        health=health,
        pos_mode_ecef_m=mode_pos,
        pos_cov_mode_enu_m2=mode_cov,
        hypotheses=tuple((p.copy(), _enu_cov(p, C), w) for p, C, w in hypotheses),
    )


def _enu_cov(pos_ecef_m: np.ndarray, cov_ecef_m2: np.ndarray) -> np.ndarray:
    R = R_enu2ecef(*(float(v) for v in ecef2lla(pos_ecef_m)[:2]))
    return R.T @ cov_ecef_m2 @ R
