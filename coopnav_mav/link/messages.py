"""Link-level messages that have no counterpart in ``coopnav_mav.core.types`` (yet): the
companion's navigation solution, the planner's status, and the lockstep handshake.

Frozen dataclasses like the core's, with the same conventions (``t_gps_s``, ECEF metres,
names carrying frame and unit).  If the core grows its own ``NavSolution``, this module
should re-export it instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STRATEGIES = ("none", "greedy", "regional")
"""COOPNAV_PLANNER_STRATEGY values by index."""

EPOCH_ACTIONS = ("hold", "goto")
"""COOPNAV_EPOCH_ACTION values by index."""

SIM_CLOCKS = ("realtime", "lockstep")
SIM_STATES = ("running", "waiting", "finished")

# COOPNAV_NAV_HEALTH bits
HEALTH_INITIALISED = 1
HEALTH_GNSS_OK = 2
HEALTH_UWB_USED = 4
HEALTH_UWB_REJECTED = 8
HEALTH_DEGRADED = 16


@dataclass(frozen=True, slots=True, eq=False)
class NavSolution:
    """The companion's UAV solution at one GNSS epoch (COOPNAV_NAV_SOLUTION).

    ``cov_pos_enu_m2`` is the 3x3 position covariance in the local ENU frame at the
    solution; ``uwb_*`` are NaN when no range was fused or tested this epoch."""

    t_gps_s: float
    epoch_seq: int
    pos_ecef_m: np.ndarray  # (3,)
    vel_ecef_mps: np.ndarray  # (3,)
    cov_pos_enu_m2: np.ndarray  # (3, 3)
    clock_bias_m: float = 0.0
    pdop_gnss: float = math.nan
    pdop_aug: float = math.nan
    sats_used: int = 0
    sats_gated: int = 0
    uwb_residual_m: float = math.nan
    uwb_test_ratio: float = math.nan
    health: int = 0


@dataclass(frozen=True, slots=True, eq=False)
class PlannerStatus:
    """The planner's decision at one epoch (COOPNAV_PLANNER_STATUS)."""

    t_gps_s: float
    epoch_seq: int
    strategy: str  # one of STRATEGIES
    target_pos_ecef_m: np.ndarray | None  # (3,) or None (no target)
    keepout_radius_m: float
    predicted_pdop: float = math.nan
    keepout_active: bool = False


@dataclass(frozen=True, slots=True)
class EpochAck:
    """Lockstep: the companion's last word to the UGV for one epoch (COOPNAV_EPOCH_ACK)."""

    t_gps_s: float
    epoch_seq: int
    action: str  # "hold" | "goto"
    target_system: int = 2
    target_component: int = 1


@dataclass(frozen=True, slots=True)
class SimStatus:
    """coopnav-sim's clock state (COOPNAV_SIM_STATUS)."""

    t_gps_s: float
    epoch_seq: int
    clock: str  # "realtime" | "lockstep"
    state: str  # "running" | "waiting" | "finished"
    timeout_s: float = 0.0
