"""UWB ranging between the UAV's and the UGV's radios, with LOS/NLOS from the site geometry.

Model (``UwbSpec``, the paper's Time Domain P410 measurements)::

    range = |p_uav - p_ugv| + b + n + o
    b = nlos_bias (61 mm) if NLOS else los_bias (0);   n ~ N(0, sigma^2), sigma = nlos_sigma
    (28 mm) or los_sigma;   o = +-outlier_m with probability outlier_prob (sign 50/50)

and no measurement beyond ``max_range_m``.  NLOS means the straight segment between the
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
    los: np.ndarray  # (E,) bool
    bias_m: np.ndarray
    noise_m: np.ndarray
    outlier_m: np.ndarray


class UwbModel:
    """Seeded UWB radio pair: three unit draws per epoch (noise, outlier test, sign);
    ``pair`` numbers the UGV (0 the first), each pair with its own streams."""

    def __init__(self, spec: UwbSpec, buildings: Sequence[Building], seed: int, pair: int = 0):
        self.spec = spec
        self.buildings = tuple(buildings)
        # the first pair (the UAV's and the first UGV's radios) keeps the streams it had
        # before a second UGV could be simulated; each further pair has its own
        sub = () if pair == 0 else (int(pair),)
        self._rng = {k: stream(seed, "uwb", v, *sub) for k, v in UWB_SUB.items()}

    def measure(self, pos_uav_enu_m, pos_ugv_enu_m) -> UwbBatch:
        """Ranges for E epochs of ENU antenna positions (E, 3) (the ENU frame is rigid, so
        its distances are the ECEF ones)."""
        pa = np.atleast_2d(np.asarray(pos_uav_enu_m, dtype=float))
        pb = np.atleast_2d(np.asarray(pos_ugv_enu_m, dtype=float))
        E = len(pa)
        w = self._rng["noise"].standard_normal(E)
        u = self._rng["outlier_u"].random(E)
        sgn = np.where(self._rng["outlier_sign"].random(E) < 0.5, -1.0, 1.0)
        sp = self.spec
        true = np.linalg.norm(pa - pb, axis=1)
        los = ~segment_blocked(pb, pa, self.buildings)
        bias = np.where(los, sp.los_bias_m, sp.nlos_bias_m)
        noise = np.where(los, sp.los_sigma_m, sp.nlos_sigma_m) * w
        outl = np.where(u < sp.outlier_prob, sgn * sp.outlier_m, 0.0)
        return UwbBatch(
            true <= sp.max_range_m, true + bias + noise + outl, true, los, bias, noise, outl
        )
