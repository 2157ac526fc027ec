"""The enumerations the core shares with the wire, each defined once.

A tuple's index is the value on the wire: the coopnav dialect's enum of the same meaning
(``coopnav_mav/link/dialect/coopnav.xml``, named beside each below).  The planner, the
simulator, the codec and the dialect all use these; ``tests/unit/test_dialect.py`` parses
the XML and fails when an entry's name or value differs, so a new value is added here and
in the XML together, at the end (the wire order of existing values never changes).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType

STRATEGIES = ("none", "greedy", "regional", "feasible")
"""How the UGV's next position is chosen (COOPNAV_PLANNER_STRATEGY): ``none`` when nothing
plans (the UGV parked or absent), ``greedy`` is the paper's 3.3.1, ``regional`` its 3.3.2,
``feasible`` ours."""

NO_STRATEGY = STRATEGIES[0]
"""The wire's word for "the companion plans nothing" (a UGV role other than ``planned``)."""

PLANNER_STRATEGIES = STRATEGIES[1:]
"""The planner's strategies (``PlannerConfig.strategy``; ``feasible`` the default)."""

DEFAULT_STRATEGY = "feasible"

UGV_ROLES = ("absent", "parked", "planned")
"""What the UGV is to the companion (``CompanionConfig.ugv_role``, ``--ugv-role``):
``absent`` (no UGV: its link is not listened to, no range), ``parked`` (a ranging anchor
the companion never commands), ``planned`` (the planner steers it)."""

VEHICLES = ("uav", "ugv")
"""Which vehicle a GNSS receiver or a truth record belongs to (COOPNAV_RECEIVER)."""

SYSTEMS = ("G", "R", "E", "C")
"""GNSS system letters, RINEX-style: GPS, GLONASS, Galileo, BeiDou (COOPNAV_GNSS_SYSTEM)."""

EPOCH_ACTIONS = ("hold", "goto")
"""What the companion decided for the UGV at one GNSS epoch (COOPNAV_EPOCH_ACTION)."""

SIM_CLOCKS = ("realtime", "lockstep")
"""How the simulator advances time (COOPNAV_SIM_CLOCK)."""

SIM_STATES = ("running", "waiting", "finished")
"""State of the simulator's clock (COOPNAV_SIM_STATE)."""

UGV_MODES: Mapping[str, int] = MappingProxyType({"MANUAL": 0, "HOLD": 4, "GUIDED": 15})
"""The UGV's modes by name, with ArduPilot Rover's ``custom_mode`` number of each
(Rover/mode.h; ardupilotmega.xml's ROVER_MODE).  ``VehicleState.mode`` is one of the names."""

UGV_MODE_NAMES: Mapping[int, str] = MappingProxyType({v: k for k, v in UGV_MODES.items()})
"""``custom_mode`` number -> mode name (the inverse of :data:`UGV_MODES`)."""

FIX_STATES = ("single", "float", "fixed")
"""The relative solution between the vehicles at one epoch (COOPNAV_FIX_STATE): ``single``
(no double differences: the UAV's receiver alone), ``float`` (double differences, the
ambiguities real-valued), ``fixed`` (their integers accepted)."""

DIFFERENTIAL_MODES = ("auto", "off")
"""Whether the navigator fuses double differences with the UGV's raw GNSS
(``NavConfig.differential``, ``--differential``): ``auto`` whenever it arrives, or ``off``."""

UGV_BACKENDS = ("pymavlink", "mavsdk")
"""How the companion talks to the UGV (``coopnav run --ugv-backend``)."""

MASK_PRESETS = ("open-sky", "building", "urban-canyon")
"""The sky masks by name (:func:`coopnav_mav.core.masks.preset`)."""

OBS_MODES = ("auto", "L1", "iono-free")
"""Which observables a RINEX file is solved with (:mod:`coopnav_mav.core.obs_prep`)."""

OUTPUTS = ("odometry", "gps-input", "global-position-sensor", "none")
"""What the companion sends the UAV's autopilot (``coopnav run --output``, repeatable):
ODOMETRY, GPS_INPUT, GLOBAL_POSITION_SENSOR (:mod:`coopnav_mav.link.navmsgs`)."""


class NavHealth(enum.IntFlag):
    """Health of the companion's navigation solution (COOPNAV_NAV_HEALTH bits)."""

    INITIALISED = 1  # the filter is initialised
    GNSS_OK = 2  # enough satellites passed the innovation gates this epoch
    UWB_USED = 4  # a UWB range was fused this epoch
    UWB_REJECTED = 8  # a UWB range arrived and failed its innovation gate
    DEGRADED = 16  # coasting, or the covariance exceeds the configured limit
