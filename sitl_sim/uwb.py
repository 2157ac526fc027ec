"""UWB ranging between the UAV's and the UGV's radios, with LOS/NLOS from the site geometry.

Model (``UwbSpec``, the paper's Time Domain P410 measurements)::

    range = |p_uav - p_ugv| + b + n + o
    b = nlos_bias (61 mm) if NLOS else los_bias (0);   n ~ N(0, sigma^2), sigma = nlos_sigma
    (28 mm) or los_sigma;   o = +-outlier_m with probability outlier_prob (sign 50/50)

and no measurement beyond ``max_range_m``.  The radio reports what a DW1000-style receiver
does, never the LOS flag (which stays in the simulator's own records, ``UwbBatch.los``):
the total received power and the first path's (dBm)::

    RX = tx_power - 20 log10(4 pi d f / c) - nlos_loss [NLOS] + N(0, shadowing^2)
    FP = RX - D,   D ~ N(fp_deficit_los, sigma_los^2) or N(fp_deficit_nlos, sigma_nlos^2),
                   D >= 0 (the first path never carries more than the whole)

each reported with ``power_noise_db`` of white noise.  NLOS means the straight segment between the
antennas passes through a building (a box: convex footprint, ground to ``height_m``): for
the ``building`` site, a UGV behind the building; for the canyon, a UGV outside the street
whose line to the UAV crosses a block below its roof.  The test is Cyrus-Beck clipping of
the segment's horizontal projection against each footprint, then a check of the segment's
height where it is inside (heights vary linearly, so the two ends of the inside interval
suffice).  Antennas are at the vehicles' reference points (no lever arms).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.constants import C_MPS
from coopnav_mav.core.sensor_specs import UwbSpec
from sitl_sim.errors import UWB_SUB, stream
from sitl_sim.scenario import Building


def _edges(footprint: Sequence[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (M, 2) and outward edge normals (M, 2) of a CCW convex polygon."""
    v = np.asarray(footprint, dtype=float)
    e = np.roll(v, -1, axis=0) - v
    n = np.column_stack((e[:, 1], -e[:, 0]))  # right-hand normal of a CCW edge points out
    return v, n


def segment_blocked(a_enu_m, b_enu_m, buildings: Sequence[Building]) -> np.ndarray:
    """True where the segment ``a -> b`` (N, 3) passes through any building (below its top)."""
    a = np.atleast_2d(np.asarray(a_enu_m, dtype=float))
    b = np.broadcast_to(np.asarray(b_enu_m, dtype=float), a.shape)
    d = b - a
    out = np.zeros(len(a), dtype=bool)
    for bld in buildings:
        v, n = _edges(bld.footprint_en_m)
        num = np.einsum("mk,nmk->nm", n, a[:, None, :2] - v[None, :, :])  # n.(A - v) (N, M)
        den = d[:, :2] @ n.T  # n.(B - A)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -num / den
        enter = den < 0
        leave = den > 0
        s_in = np.max(np.where(enter, s, 0.0), axis=1, initial=0.0)
        s_out = np.min(np.where(leave, s, 1.0), axis=1, initial=1.0)
        parallel_out = np.any((den == 0) & (num > 0), axis=1)
        crosses = (s_in < s_out) & ~parallel_out
        z_in = a[:, 2] + s_in * d[:, 2]
        z_out = a[:, 2] + s_out * d[:, 2]
        out |= crosses & (np.minimum(z_in, z_out) < bld.height_m)
    return out


@dataclass(frozen=True, slots=True, eq=False)
class UwbBatch:
    """UWB ranges for E epochs with their error terms (``valid`` False beyond max range)."""

    valid: np.ndarray  # (E,)
    range_m: np.ndarray
    range_true_m: np.ndarray
    los: np.ndarray  # (E,) bool: the simulator's truth, never reported
    bias_m: np.ndarray
    noise_m: np.ndarray
    outlier_m: np.ndarray
    rx_power_dbm: np.ndarray  # (E,) reported total received power
    fp_power_dbm: np.ndarray  # (E,) reported first-path power


def free_space_loss_db(range_m, carrier_hz: float) -> np.ndarray:
    """Friis free-space path loss ``20 log10(4 pi d f / c)`` (dB) at ``range_m``."""
    d = np.maximum(np.asarray(range_m, dtype=float), 0.1)
    return 20.0 * np.log10(4.0 * np.pi * d * carrier_hz / C_MPS)


class UwbModel:
    """Seeded UWB radio pair: per epoch three unit draws (noise, outlier test, sign) and a
    block of four for the signal report (shadowing, first-path deficit, two report
    noises)."""

    def __init__(self, spec: UwbSpec, buildings: Sequence[Building], seed: int):
        self.spec = spec
        self.buildings = tuple(buildings)
        self._rng = {k: stream(seed, "uwb", v) for k, v in UWB_SUB.items()}

    def measure(self, pos_uav_enu_m, pos_ugv_enu_m) -> UwbBatch:
        """Ranges for E epochs of ENU antenna positions (E, 3) (the ENU frame is rigid, so
        its distances are the ECEF ones)."""
        pa = np.atleast_2d(np.asarray(pos_uav_enu_m, dtype=float))
        pb = np.atleast_2d(np.asarray(pos_ugv_enu_m, dtype=float))
        E = len(pa)
        w = self._rng["noise"].standard_normal(E)
        u = self._rng["outlier_u"].random(E)
        sgn = np.where(self._rng["outlier_sign"].random(E) < 0.5, -1.0, 1.0)
        wp = self._rng["power"].standard_normal((E, 4))
        sp = self.spec
        true = np.linalg.norm(pa - pb, axis=1)
        los = ~segment_blocked(pb, pa, self.buildings)
        bias = np.where(los, sp.los_bias_m, sp.nlos_bias_m)
        noise = np.where(los, sp.los_sigma_m, sp.nlos_sigma_m) * w
        outl = np.where(u < sp.outlier_prob, sgn * sp.outlier_m, 0.0)
        rx = (sp.tx_power_dbm - free_space_loss_db(true, sp.carrier_hz)
              - np.where(los, 0.0, sp.nlos_loss_db) + sp.shadowing_db * wp[:, 0])  # fmt: skip
        deficit = np.where(los, sp.fp_deficit_los_db + sp.fp_deficit_los_sigma_db * wp[:, 1],
                           sp.fp_deficit_nlos_db + sp.fp_deficit_nlos_sigma_db * wp[:, 1])  # fmt: skip
        fp = rx - np.maximum(deficit, 0.0)
        return UwbBatch(
            true <= sp.max_range_m, true + bias + noise + outl, true, los, bias, noise, outl,
            rx + sp.power_noise_db * wp[:, 2], fp + sp.power_noise_db * wp[:, 3],
        )  # fmt: skip
