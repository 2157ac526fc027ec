"""Vectorised evaluation of Keplerian broadcast ephemerides and almanacs (GPS, Galileo, BeiDou).

Model (IS-GPS-200 Table 20-IV; Galileo OS SIS ICD 5.1.1; BDS-SIS-ICD 5.2.4), per record,
with ``tk = t - toe`` in the record's own time scale:

    A = sqrtA^2,  n = sqrt(mu / A^3) + dn,  M = M0 + n tk,  M = E - e sin E (Newton)
    nu = atan2(sqrt(1 - e^2) sin E, cos E - e),  phi = nu + omega
    u = phi + Cus sin 2phi + Cuc cos 2phi
    r = A (1 - e cos E) + Crs sin 2phi + Crc cos 2phi
    i = i0 + IDOT tk + Cis sin 2phi + Cic cos 2phi
    Omega = Omega0 + (OmegaDot - OMEGA_E) tk - OMEGA_E toe
    x = r cos u cos Omega - r sin u cos i sin Omega
    y = r cos u sin Omega + r sin u cos i cos Omega,  z = r sin u sin i

Velocities are the analytic time derivatives of the same expressions (ECEF, rotating).

BeiDou GEO satellites (C01-C05, C59-C63) use ``Omega = Omega0 + OmegaDot tk - OMEGA_E toe``
(an inertial-like node) and then ``p = Rz(OMEGA_E tk) Rx(-5 deg) p_GK`` with
``Rx(a) = [[1,0,0],[0,cos a,sin a],[0,-sin a,cos a]]``,
``Rz(a) = [[cos a,sin a,0],[-sin a,cos a,0],[0,0,1]]`` (BDS-SIS-ICD-2.0 Table 5-11).

Satellite clock, with ``dt = t - toc``:

    dt_sv = af0 + af1 dt + af2 dt^2 + F e sqrtA sin E,   F = -2 sqrt(mu) / c^2

The relativistic term uses each system's ``mu``.  Group delays (TGD/BGD) are *not* in
``dt_sv``: it is the clock of the system's ionosphere-free reference signal pair, like IGS
precise clocks; single-frequency users subtract the record's ``tgd_s`` (see
:class:`KeplerRecords`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.orbits.base import C_MPS

BDS_GEO_PRNS = frozenset((1, 2, 3, 4, 5, 59, 60, 61, 62, 63))
_GEO_TILT_RAD = np.deg2rad(-5.0)
_KEPLER_TOL_RAD = 1e-14
_KEPLER_MAX_ITER = 30


def is_bds_geo(sat_id: str) -> bool:
    """True for BeiDou GEO satellites, which use the tilted-frame orbit model."""
    return sat_id[0] == "C" and int(sat_id[1:]) in BDS_GEO_PRNS


@dataclass(frozen=True, slots=True, eq=False)
class KeplerRecords:
    """Keplerian ephemeris records, one row each (struct of arrays, immutable).

    Epochs are continuous GPS seconds; ``toe_sow_s`` is the toe as broadcast (seconds of
    the system's own week) because the node longitude formula needs it.  ``tgd_s`` is the
    group delay a single-frequency user subtracts from ``dt_sv``: GPS TGD (L1 C/A), Galileo
    BGD(E1,E5b) for I/NAV or BGD(E1,E5a) for F/NAV, BeiDou TGD1 (B1I).  ``half_window_s``
    is the half-width of the interval around toe in which the record may be used.
    """

    sat_ids: tuple[str, ...]
    toe_gps_s: np.ndarray
    toe_sow_s: np.ndarray
    toc_gps_s: np.ndarray
    af0_s: np.ndarray
    af1_sps: np.ndarray
    af2_sps2: np.ndarray
    sqrt_a_sqrtm: np.ndarray
    ecc: np.ndarray
    i0_rad: np.ndarray
    omega0_rad: np.ndarray
    argp_rad: np.ndarray
    m0_rad: np.ndarray
    delta_n_rps: np.ndarray
    idot_rps: np.ndarray
    omega_dot_rps: np.ndarray
    cuc_rad: np.ndarray
    cus_rad: np.ndarray
    crc_m: np.ndarray
    crs_m: np.ndarray
    cic_rad: np.ndarray
    cis_rad: np.ndarray
    tgd_s: np.ndarray
    health: np.ndarray
    iode: np.ndarray
    half_window_s: np.ndarray
    preference: np.ndarray  # lower is preferred among records of one satellite (e.g. I/NAV)
    mu_m3ps2: np.ndarray
    omega_e_rps: np.ndarray
    geo: np.ndarray  # bool: BeiDou GEO model

    def __len__(self) -> int:
        return len(self.sat_ids)

    def take(self, idx: np.ndarray) -> KeplerRecords:
        """The records at ``idx`` (fancy indexing on every array)."""
        kw = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            kw[f.name] = tuple(v[i] for i in idx) if f.name == "sat_ids" else v[idx]
        return KeplerRecords(**kw)

    @staticmethod
    def from_columns(sat_ids: list[str], cols: dict[str, list[float]]) -> KeplerRecords:
        """Build from per-field lists (parser helper); arrays are made read-only."""
        kw: dict[str, object] = {"sat_ids": tuple(sat_ids)}
        for f in dataclasses.fields(KeplerRecords):
            if f.name == "sat_ids":
                continue
            dtype = bool if f.name == "geo" else float
            a = np.asarray(cols[f.name], dtype=dtype)
            a.flags.writeable = False
            kw[f.name] = a
        return KeplerRecords(**kw)


def solve_kepler(m_rad: np.ndarray, ecc: np.ndarray) -> np.ndarray:
    """Eccentric anomaly ``E`` from ``M = E - e sin E`` (Newton, vectorised)."""
    e_anom = np.array(m_rad, dtype=float, copy=True)
    for _ in range(_KEPLER_MAX_ITER):
        step = (e_anom - ecc * np.sin(e_anom) - m_rad) / (1.0 - ecc * np.cos(e_anom))
        e_anom -= step
        if not np.any(np.abs(step) > _KEPLER_TOL_RAD):
            break
    return e_anom


def kepler_states(
    rec: KeplerRecords, t_gps_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ECEF position (N,3) m, velocity (N,3) m/s, clock bias (N,) s and drift (N,) s/s of
    record ``k`` at ``t_gps_s[k]`` (model in the module docstring)."""
    tk = np.asarray(t_gps_s, dtype=float) - rec.toe_gps_s
    mu, we = rec.mu_m3ps2, rec.omega_e_rps
    a = rec.sqrt_a_sqrtm**2
    e = rec.ecc
    n = np.sqrt(mu / a**3) + rec.delta_n_rps
    ea = solve_kepler(rec.m0_rad + n * tk, e)
    sin_e, cos_e = np.sin(ea), np.cos(ea)
    one_m_ecos = 1.0 - e * cos_e
    sq = np.sqrt(1.0 - e * e)
    nu = np.arctan2(sq * sin_e, cos_e - e)
    phi = nu + rec.argp_rad
    s2, c2 = np.sin(2 * phi), np.cos(2 * phi)
    u = phi + rec.cus_rad * s2 + rec.cuc_rad * c2
    r = a * one_m_ecos + rec.crs_m * s2 + rec.crc_m * c2
    inc = rec.i0_rad + rec.idot_rps * tk + rec.cis_rad * s2 + rec.cic_rad * c2
    # GEO nodes are propagated in the inertial-like frame and rotated afterwards.
    node_rate = rec.omega_dot_rps - np.where(rec.geo, 0.0, we)
    node = rec.omega0_rad + node_rate * tk - we * rec.toe_sow_s

    e_dot = n / one_m_ecos
    phi_dot = sq * e_dot / one_m_ecos
    u_dot = phi_dot * (1.0 + 2.0 * (rec.cus_rad * c2 - rec.cuc_rad * s2))
    r_dot = a * e * sin_e * e_dot + 2.0 * phi_dot * (rec.crs_m * c2 - rec.crc_m * s2)
    i_dot = rec.idot_rps + 2.0 * phi_dot * (rec.cis_rad * c2 - rec.cic_rad * s2)

    cu, su = np.cos(u), np.sin(u)
    xp, yp = r * cu, r * su
    xp_dot = r_dot * cu - r * u_dot * su
    yp_dot = r_dot * su + r * u_dot * cu
    cn, sn = np.cos(node), np.sin(node)
    ci, si = np.cos(inc), np.sin(inc)
    x = xp * cn - yp * ci * sn
    y = xp * sn + yp * ci * cn
    z = yp * si
    vx = xp_dot * cn - yp_dot * ci * sn + yp * si * sn * i_dot - y * node_rate
    vy = xp_dot * sn + yp_dot * ci * cn - yp * si * cn * i_dot + x * node_rate
    vz = yp_dot * si + yp * ci * i_dot
    pos = np.column_stack((x, y, z))
    vel = np.column_stack((vx, vy, vz))
    if np.any(rec.geo):
        g = np.flatnonzero(rec.geo)
        pos[g], vel[g] = _geo_rotate(pos[g], vel[g], we[g] * tk[g], we[g])

    f_rel = -2.0 * np.sqrt(mu) / C_MPS**2
    dt = np.asarray(t_gps_s, dtype=float) - rec.toc_gps_s
    clk = rec.af0_s + dt * (rec.af1_sps + dt * rec.af2_sps2) + f_rel * e * rec.sqrt_a_sqrtm * sin_e
    drift = rec.af1_sps + 2.0 * rec.af2_sps2 * dt + f_rel * e * rec.sqrt_a_sqrtm * cos_e * e_dot
    return pos, vel, clk, drift


def _geo_rotate(
    p_gk: np.ndarray, v_gk: np.ndarray, angle_rad: np.ndarray, rate_rps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``p = Rz(angle) Rx(-5 deg) p_GK`` and its derivative (``angle`` grows at ``rate``)."""
    cx, sx = np.cos(_GEO_TILT_RAD), np.sin(_GEO_TILT_RAD)
    # Rx(-5 deg) applied to positions and velocities
    py = cx * p_gk[:, 1] + sx * p_gk[:, 2]
    pz = -sx * p_gk[:, 1] + cx * p_gk[:, 2]
    px = p_gk[:, 0]
    vy = cx * v_gk[:, 1] + sx * v_gk[:, 2]
    vz = -sx * v_gk[:, 1] + cx * v_gk[:, 2]
    vx = v_gk[:, 0]
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    pos = np.column_stack((c * px + s * py, -s * px + c * py, pz))
    # d/dt Rz(angle) = rate * [[-s, c, 0], [-c, -s, 0], [0, 0, 0]]
    vel = np.column_stack(
        (
            c * vx + s * vy + rate_rps * (-s * px + c * py),
            -s * vx + c * vy + rate_rps * (-c * px - s * py),
            vz,
        )
    )
    return pos, vel
