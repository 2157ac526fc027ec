"""Standalone single-point positioning (SPP): iterative least squares on pseudoranges.

Model per satellite ``i`` (the ``GnssEpoch`` model with the errors a receiver cannot know
left in the residual)::

    P_i + c dt_sv,i - T_i(el) = | R3(OMEGA_E tau_i) p_sv,i - r | + c dt_rx

with ``p_sv`` the broadcast position at transmit time in the transmit-time ECEF frame,
``tau_i = |p_sv,i - r| / c`` (the Sagnac rotation R3 of ``core.orbits.sagnac_rotate``), and
``T`` the Saastamoinen/Black-Eisner troposphere of :mod:`coopnav_mav.core.atmosphere` at the
current estimate (standard humidity).  Unknowns ``x = [r (ECEF, m), c dt_rx (m)]``: one
receiver clock for every system (no inter-system biases).  Gauss-Newton with unit weights
(the paper's DOP geometry), each epoch iterated until its step is below
:data:`FROZEN_M` (then left alone: Gauss-Newton converges quadratically here, so the next
step would be ~1e-13 m, below the position's round-off) or a fixed number of iterations
has been made; an epoch's iterations depend on it alone, so a batch of epochs and one
epoch give the same numbers.  The elevation mask and troposphere are applied once the
estimate is near the Earth's surface.  Velocity and clock drift follow from the Doppler by linear
least squares on the same geometry: ``-lambda D_i - u_i . v_sv,i = -u_i . v + c ddt_rx``
(satellite clock drift neglected: < 1 cm/s).

Fix quality: ``fix_type`` 3 when at least 4 satellites were used and the last step moved
the solution < 1 mm, else 1 (no fix: NaN position); DOPs from ``core.dop`` in the local
ENU frame of the solution; ``hacc = sigma_code * HDOP``, ``vacc = sigma_code * VDOP`` where
``sigma_code`` is the effective user-range error the caller states (the simulator passes
``sqrt(code^2 + multipath^2 + orbit^2)`` of its receiver).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav_mav.core import atmosphere, dop
from coopnav_mav.core.frames import ecef2lla
from coopnav_mav.core.masks import DEFAULT_EL_MASK_RAD
from coopnav_mav.core.orbits import C_MPS, OMEGA_E_WGS84_RPS, sagnac_rotate
from coopnav_mav.core.types import GnssEpoch, StandaloneFix

SIGMA_CODE_DEFAULT_M = 3.0
"""User-range error assumed for hacc/vacc when the caller gives none."""
N_ITER_COLD = 10  # from the Earth's centre
N_ITER_WARM = 6  # from a position within a few km
CONVERGED_M = 1e-3
FROZEN_M = 1e-6  # an epoch whose step is below this is not iterated again
NEAR_SURFACE_M = 6.0e6  # |r| beyond which elevation and troposphere are meaningful
COND_MAX = 1e12
FIX_NONE = 1
FIX_3D = 3


def enu_rotations(lat_rad, lon_rad) -> np.ndarray:
    """``R_enu2ecef`` (E, 3, 3) for many points, columns east/north/up (the batched form of
    ``core.frames.R_enu2ecef``)."""
    sl, cl = np.sin(lat_rad), np.cos(lat_rad)
    so, co = np.sin(lon_rad), np.cos(lon_rad)
    R = np.empty((np.size(sl), 3, 3))
    R[:, :, 0] = np.column_stack((-so, co, np.zeros_like(so)))
    R[:, :, 1] = np.column_stack((-sl * co, -sl * so, cl))
    R[:, :, 2] = np.column_stack((cl * co, cl * so, sl))
    return R


@dataclass(frozen=True, slots=True, eq=False)
class SppBatch:
    """Solutions for E epochs (struct of arrays); ``used`` (E, S) marks the rows used."""

    fix_type: np.ndarray  # (E,) int
    pos_ecef_m: np.ndarray  # (E, 3), NaN without a fix
    vel_ecef_mps: np.ndarray
    clock_bias_m: np.ndarray
    clock_drift_mps: np.ndarray
    gdop: np.ndarray
    pdop: np.ndarray
    hdop: np.ndarray
    vdop: np.ndarray
    hacc_m: np.ndarray
    vacc_m: np.ndarray
    used: np.ndarray  # (E, S) bool
    residual_rms_m: np.ndarray


_EQUATOR_ECEF_M = np.array([6_378_137.0, 0.0, 0.0])  # stand-in where |r| is too small


def _geodetic_up(x: np.ndarray, near: np.ndarray):
    safe = np.where(near[:, None], x, _EQUATOR_ECEF_M)
    lat, lon, h = ecef2lla(safe)
    lat, lon, h = np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(h)
    return lat, lon, h, enu_rotations(lat, lon)


def spp_batch(
    pseudorange_m: np.ndarray,
    sat_pos_ecef_m: np.ndarray,
    sat_clock_m: np.ndarray,
    doppler_hz: np.ndarray | None = None,
    wavelength_m: np.ndarray | None = None,
    sat_vel_ecef_mps: np.ndarray | None = None,
    init_pos_ecef_m: np.ndarray | None = None,
    el_mask_rad: float = DEFAULT_EL_MASK_RAD,
    tropo: bool = True,
    sigma_code_m: float = SIGMA_CODE_DEFAULT_M,
    n_iter: int | None = None,
) -> SppBatch:
    """SPP for E epochs of up to S satellites each (module docstring).

    Arrays are (E, S) / (E, S, 3) with NaN where a satellite has no observation;
    ``wavelength_m`` is (S,) or (E, S).  ``init_pos_ecef_m`` (3,) or (E, 3) starts the
    iteration (the Earth's centre when None)."""
    pr = np.atleast_2d(np.asarray(pseudorange_m, dtype=float))
    E, S = pr.shape
    sat = np.asarray(sat_pos_ecef_m, dtype=float).reshape(E, S, 3)
    sclk = np.asarray(sat_clock_m, dtype=float).reshape(E, S)
    present = np.isfinite(pr) & np.all(np.isfinite(sat), axis=-1) & np.isfinite(sclk)
    sat0 = np.where(present[..., None], sat, 0.0)
    pr0 = np.where(present, pr + sclk, 0.0)
    if init_pos_ecef_m is None:
        x = np.zeros((E, 3))
        n_iter = N_ITER_COLD if n_iter is None else n_iter
    else:
        x = np.broadcast_to(np.asarray(init_pos_ecef_m, dtype=float), (E, 3)).copy()
        n_iter = N_ITER_WARM if n_iter is None else n_iter
    cdt = np.zeros(E)
    step = np.full(E, np.inf)
    use = present.copy()
    n_used = use.sum(axis=1)
    active = np.ones(E, dtype=bool)
    for _ in range(n_iter):
        if not active.any():
            break
        rot, u, rho, use, el, lat, h, near, _ = _geometry(sat0, x, present, el_mask_rad)
        corr = pr0.copy()
        if tropo and np.any(near):
            corr -= np.where(
                near[:, None], atmosphere.tropo_slant_m(lat[:, None], h[:, None], el), 0.0
            )
        res = np.where(use, corr - rho - cdt[:, None], 0.0)
        G = np.concatenate((-u, np.ones((E, S, 1))), axis=-1) * use[..., None]
        A = np.einsum("esi,esj->eij", G, G)
        b = np.einsum("esi,es->ei", G, res)
        n_used = use.sum(axis=1)
        ok = n_used >= 4
        if np.any(ok):
            ok[ok] = np.linalg.cond(A[ok]) < COND_MAX
        ok &= active
        dx = np.zeros((E, 4))
        if np.any(ok):
            dx[ok] = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
        x += dx[:, :3]
        cdt += dx[:, 3]
        step = np.where(ok, np.linalg.norm(dx[:, :3], axis=1), np.where(active, np.inf, step))
        active &= ~(step < FROZEN_M)
    rot, u, rho, use, el, lat, h, near, R = _geometry(sat0, x, present, el_mask_rad)
    fix_ok = (step < CONVERGED_M) & (use.sum(axis=1) >= 4) & near
    # residual RMS with the final geometry
    corr = pr0 - (
        np.where(near[:, None], atmosphere.tropo_slant_m(lat[:, None], h[:, None], el), 0.0)
        if tropo
        else 0.0
    )
    res = np.where(use, corr - rho - cdt[:, None], 0.0)
    k = np.maximum(use.sum(axis=1), 1)
    rms = np.sqrt(np.sum(res * res, axis=1) / k)
    # DOPs in the local ENU frame of the solution (R: its ENU axes, from the final geometry)
    u_enu = np.einsum("esk,ekj->esj", u, R)
    Genu = np.concatenate((-u_enu, np.ones((E, S, 1))), axis=-1) * use[..., None]
    dops = np.full((E, 4), np.inf)  # gdop, pdop, hdop, vdop
    for e in np.flatnonzero(fix_ok):  # a loop over epochs (cheap), not over satellites
        H, _ = dop.normal_inverse(Genu[e][use[e]])
        if H is None:
            fix_ok[e] = False
            continue
        d = dop.dops_from_H(H)
        dops[e] = (d.gdop, d.pdop, d.hdop, d.vdop)
    # velocity and clock drift from Doppler
    vel = np.full((E, 3), np.nan)
    drift = np.full(E, np.nan)
    if doppler_hz is not None and wavelength_m is not None and sat_vel_ecef_mps is not None:
        D = np.asarray(doppler_hz, dtype=float).reshape(E, S)
        lam = np.broadcast_to(np.asarray(wavelength_m, dtype=float), (E, S))
        sv = np.asarray(sat_vel_ecef_mps, dtype=float).reshape(E, S, 3)
        tau = rho / C_MPS
        sv_rot = sagnac_rotate(np.where(present[..., None], sv, 0.0), tau, OMEGA_E_WGS84_RPS)
        vuse = use & np.isfinite(D)
        y = np.where(vuse, -lam * np.where(vuse, D, 0.0) - np.sum(u * sv_rot, axis=-1), 0.0)
        Gv = np.concatenate((-u, np.ones((E, S, 1))), axis=-1) * vuse[..., None]
        Av = np.einsum("esi,esj->eij", Gv, Gv)
        bv = np.einsum("esi,es->ei", Gv, y)
        vok = fix_ok & (vuse.sum(axis=1) >= 4)
        if np.any(vok):
            vok[vok] = np.linalg.cond(Av[vok]) < COND_MAX
        if np.any(vok):
            sol = np.linalg.solve(Av[vok], bv[vok][..., None])[..., 0]
            vel[vok] = sol[:, :3]
            drift[vok] = sol[:, 3]
    pos = np.where(fix_ok[:, None], x, np.nan)
    return SppBatch(
        fix_type=np.where(fix_ok, FIX_3D, FIX_NONE).astype(int),
        pos_ecef_m=pos,
        vel_ecef_mps=vel,
        clock_bias_m=np.where(fix_ok, cdt, np.nan),
        clock_drift_mps=drift,
        gdop=dops[:, 0],
        pdop=dops[:, 1],
        hdop=dops[:, 2],
        vdop=dops[:, 3],
        hacc_m=np.where(fix_ok, sigma_code_m * dops[:, 2], np.inf),
        vacc_m=np.where(fix_ok, sigma_code_m * dops[:, 3], np.inf),
        used=use & fix_ok[:, None],
        residual_rms_m=np.where(fix_ok, rms, np.nan),
    )


def _geometry(sat0, x, present, el_mask_rad):
    """Sagnac-rotated satellite positions, unit LOS, ranges, usable rows, elevations, the
    estimate's latitude and height, whether it is near the surface, its ENU axes."""
    d0 = sat0 - x[:, None, :]
    tau = np.sqrt(np.sum(d0 * d0, axis=-1)) / C_MPS
    rot = sagnac_rotate(sat0, tau, OMEGA_E_WGS84_RPS)
    d = rot - x[:, None, :]
    rho = np.sqrt(np.sum(d * d, axis=-1))
    u = d / np.where(rho > 0, rho, 1.0)[..., None]
    near = np.linalg.norm(x, axis=1) > NEAR_SURFACE_M
    lat, lon, h, R = _geodetic_up(x, near)
    up = R[:, :, 2]
    el = np.arcsin(np.clip(np.einsum("esk,ek->es", u, up), -1.0, 1.0))
    use = present & (~near[:, None] | (el > el_mask_rad))
    return rot, u, rho, use, el, lat, h, near, R


def solve_spp(
    epoch: GnssEpoch,
    init_pos_ecef_m: np.ndarray | None = None,
    el_mask_rad: float = DEFAULT_EL_MASK_RAD,
    tropo: bool = True,
    sigma_code_m: float = SIGMA_CODE_DEFAULT_M,
) -> StandaloneFix:
    """The standalone fix of one epoch (module docstring); ``fix_type`` 1 and NaN position
    when fewer than 4 satellites clear the mask or the iteration does not converge."""
    b = spp_batch(
        epoch.pseudorange_m[None, :],
        epoch.sat_pos_ecef_m[None, :, :],
        epoch.sat_clock_m[None, :],
        doppler_hz=epoch.doppler_hz[None, :],
        wavelength_m=epoch.wavelength_m[None, :],
        sat_vel_ecef_mps=epoch.sat_vel_ecef_mps[None, :, :],
        init_pos_ecef_m=init_pos_ecef_m,
        el_mask_rad=el_mask_rad,
        tropo=tropo,
        sigma_code_m=sigma_code_m,
    )
    return fix_from_batch(b, 0, epoch.t_gps_s, epoch.vehicle, epoch.sat_ids)


def fix_from_batch(b: SppBatch, e: int, t_gps_s: float, vehicle: str, sat_ids) -> StandaloneFix:
    """Row ``e`` of a batch as a :class:`StandaloneFix` (``sat_ids`` are the batch columns)."""
    used = tuple(s for s, u in zip(sat_ids, b.used[e], strict=True) if u)
    return StandaloneFix(
        t_gps_s=float(t_gps_s),
        vehicle=vehicle,
        fix_type=int(b.fix_type[e]),
        pos_ecef_m=b.pos_ecef_m[e].copy(),
        vel_ecef_mps=b.vel_ecef_mps[e].copy(),
        clock_bias_m=float(b.clock_bias_m[e]),
        pdop=float(b.pdop[e]),
        hdop=float(b.hdop[e]),
        vdop=float(b.vdop[e]),
        hacc_m=float(b.hacc_m[e]),
        vacc_m=float(b.vacc_m[e]),
        sat_ids_used=used,
        clock_drift_mps=float(b.clock_drift_mps[e]),
    )
