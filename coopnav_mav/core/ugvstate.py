"""What the companion knows of one UGV: its reported state, its last range, its heading and
what the planner needs from its past (:class:`UgvBook`).  The companion holds one per UGV
(:attr:`coopnav_mav.core.companion.Companion.ugvs`) and is their only owner: the planner,
the augmented PDOP and the views read them there.

A UGV is known by its vehicle name (its link's: ``ugv``, ``ugv2``) and by the anchor id its
UWB radio reports in each range (RANGING_BEACON's ``beacon_id``: its MAVLink system id).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.models import uwb_range
from coopnav_mav.core.types import UwbRange, VehicleState

STALE_RANGE_S = 5.0
"""The last range's anchor accuracy describes the UGV for this long."""
FRESH_STATE_S = 1.5
"""A UGV's state this old or older is no basis for a plan."""
LOS_MEMORY_S = 120.0
"""The planner counts the lines of sight of this long past as already in the filter: the
correlation time of the UGV's GNSS error (the paper's multipath tau)."""
LOS_SPACING_M = 2.0
"""...one per this much of the UGV's travel (a parked UGV: one)."""
SIGMA_UNKNOWN_M = 5.0
"""The UGV's sigma assumed for the keep-out when no range has said it lately."""
HEADING_MIN_SPEED_MPS = 0.2
"""The UGV's heading is its velocity's above this speed (else the last one known)."""


@dataclass(slots=True, eq=False)
class UgvBook:
    """One UGV as the companion has it (module docstring)."""

    vehicle: str
    anchor_id: int
    state: VehicleState | None = None
    state_t: float | None = None
    range: UwbRange | None = None  # the last range from its radio
    range_fused_t: float | None = None  # when the filter last fused one of its ranges
    pos_ecef_m: np.ndarray | None = None  # where it last said it was (state or range)
    target_enu_m: np.ndarray | None = None  # the planner's last target for it
    heading_rad: float | None = None  # ENU, from east
    los: deque = field(default_factory=deque)  # (t, anchor ENU) of its fused ranges

    def on_state(self, ev: VehicleState) -> None:
        self.state, self.state_t = ev, ev.t_gps_s
        if np.all(np.isfinite(ev.pos_ecef_m)):
            self.pos_ecef_m = np.asarray(ev.pos_ecef_m, dtype=float).copy()

    def on_range(self, u: UwbRange) -> None:
        self.range = u
        if np.all(np.isfinite(u.anchor_pos_ecef_m)):
            self.pos_ecef_m = np.asarray(u.anchor_pos_ecef_m, dtype=float).copy()

    def fresh(self, t: float) -> bool:
        """Its state is recent enough to plan on."""
        return self.state is not None and abs(self.state_t - t) < FRESH_STATE_S

    def _range_fresh(self, t: float) -> UwbRange | None:
        u = self.range
        return u if u is not None and abs(u.t_gps_s - t) <= STALE_RANGE_S else None

    def sigma_h_m(self, t: float) -> float:
        """Its horizontal sigma per axis from the last range's hacc (the horizontal radial
        accuracy: hacc / sqrt(2) an axis), or :data:`SIGMA_UNKNOWN_M`."""
        u = self._range_fresh(t)
        if u is None or not math.isfinite(u.anchor_hacc_m):
            return SIGMA_UNKNOWN_M
        return float(u.anchor_hacc_m) / math.sqrt(2.0)

    def sigma_v_m(self, t: float) -> float:
        """Its vertical sigma from the last range's vacc, or :data:`SIGMA_UNKNOWN_M`."""
        u = self._range_fresh(t)
        if u is None or not math.isfinite(u.anchor_vacc_m):
            return SIGMA_UNKNOWN_M
        return float(u.anchor_vacc_m)

    def on_fused(self, u: UwbRange) -> None:
        """The filter took this range (its gate passed it)."""
        self.range_fused_t = u.t_gps_s

    def fused_range(self, t: float) -> UwbRange | None:
        """This epoch's range when the filter fused it (and so trusts it)."""
        u = self.range
        if u is None or self.range_fused_t != u.t_gps_s or abs(u.t_gps_s - t) >= 0.5:
            return None
        return u

    def update_heading(self, frame: LocalFrame) -> None:
        st = self.state
        if st is None or not np.all(np.isfinite(st.vel_ecef_mps)):
            return
        v = frame.vec_ecef2enu(st.vel_ecef_mps)
        if math.hypot(v[0], v[1]) > HEADING_MIN_SPEED_MPS:
            self.heading_rad = math.atan2(v[1], v[0])

    def anchor_terms(self, frame: LocalFrame, t: float):
        """For the ``filter`` objective: its reported position covariance (ENU, from the last
        range's hacc/vacc) and where it stood for the ranges the filter fused over the last
        :data:`LOS_MEMORY_S` (their lines of sight are in the filter's P), one point per
        :data:`LOS_SPACING_M` of its travel."""
        fused = self.fused_range(t) is not None
        u = self._range_fresh(t)
        if u is None:
            self.los.clear()
            return None, None
        h = u.anchor_hacc_m if math.isfinite(u.anchor_hacc_m) else math.nan
        v = u.anchor_vacc_m if math.isfinite(u.anchor_vacc_m) else h
        # hacc read as the navigator reads it: the horizontal radial sigma (hacc^2/2 an axis)
        ok = math.isfinite(h) and math.isfinite(v)
        cov = np.diag(uwb_range.anchor_var_enu(h, v)) if ok else None
        if fused and abs(u.t_gps_s - t) < 1e-3 and np.all(np.isfinite(u.anchor_pos_ecef_m)):
            a = frame.ecef2enu(u.anchor_pos_ecef_m)
            if not self.los or np.linalg.norm(a - self.los[-1][1]) >= LOS_SPACING_M:
                self.los.append((t, a))
        while self.los and t - self.los[0][0] > LOS_MEMORY_S:
            self.los.popleft()
        return cov, np.array([a for _, a in self.los]) if self.los else None
