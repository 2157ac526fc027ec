"""Link-only messages: the lockstep handshake between coopnav-sim and the companion.

The companion's outputs (``NavSolution``, ``PlannerStatus``) are core types
(:mod:`coopnav_mav.core.types`); these two exist only on the wire.  Frozen dataclasses with
the core's conventions (``t_gps_s``, names carrying frame and unit); their ``action``,
``clock`` and ``state`` are names from :mod:`coopnav_mav.core.enums`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class EpochAck:
    """Lockstep: the companion's last word to the UGV for one epoch (COOPNAV_EPOCH_ACK)."""

    t_gps_s: float
    epoch_seq: int
    action: str  # one of EPOCH_ACTIONS: "hold" | "goto"
    target_system: int = 2
    target_component: int = 1


@dataclass(frozen=True, slots=True)
class SimStatus:
    """coopnav-sim's clock state (COOPNAV_SIM_STATUS)."""

    t_gps_s: float
    epoch_seq: int
    clock: str  # one of SIM_CLOCKS: "realtime" | "lockstep"
    state: str  # one of SIM_STATES: "running" | "waiting" | "finished"
    timeout_s: float = 0.0
