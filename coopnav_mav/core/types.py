"""The typed events and commands that flow through coopnav.

This is the one contract between the simulated world (``sitl_sim``), the MAVLink link layer
(``coopnav_mav.link``), the navigation filter and the planner.  Every event is a frozen
dataclass; arrays are numpy arrays that must not be mutated after construction.

Conventions (see ``docs/architecture.md``):

* time ``t_gps_s``: continuous GPS seconds since 1980-01-06 (``core.gnss_time``);
* positions/velocities in ECEF (WGS-84) metres and m/s unless the name says otherwise;
* body frame FRD (x forward, y right, z down), as MAVLink's HIL_SENSOR;
* attitude quaternion ``q_b2e_wxyz`` rotates body-frame vectors into ECEF (scalar first);
* satellite ids in RINEX style: ``G05``, ``E11``, ``R03``, ``C21``;
* ``sat_clock_m`` is ``c * dt_sv`` (satellite clock offset in metres): a corrected pseudorange
  is ``pseudorange_m + sat_clock_m``;
* ``sat_pos_ecef_m`` is the broadcast satellite position at the signal's transmit time,
  expressed in the ECEF frame *of the transmit instant* (as RINEX ephemerides give it); the
  user applies the Earth-rotation (Sagnac) correction.

Dataclasses that hold arrays use ``eq=False`` (array equality is ambiguous); compare fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from coopnav_mav.core.enums import NavHealth


@dataclass(frozen=True, slots=True, eq=False)
class ImuSample:
    """One IMU sample: mean specific force and angular rate over ``[t_gps_s - dt_s, t_gps_s]``."""

    t_gps_s: float
    dt_s: float
    f_b_mps2: np.ndarray  # (3,) specific force, body FRD, m/s^2
    w_ib_b_rps: np.ndarray  # (3,) angular rate of body w.r.t. inertial space, body FRD, rad/s
    vehicle: str = "uav"


@dataclass(frozen=True, slots=True, eq=False)
class GnssEpoch:
    """Raw observations of one receiver at one epoch (struct of arrays, one row a satellite).

    Model (simulator and filter agree on it):
    ``pseudorange_m = r + c*dt_rx - sat_clock_m + T + I + mp + eps`` and
    ``carrier_cycles * wavelength_m = r + c*dt_rx - sat_clock_m + T - I + N*lambda + mp_phi + eps_phi``
    where ``r`` includes the Sagnac term.

    A dual-frequency receiver also fills the ``*_f2*`` arrays (None for one frequency):
    the same observables on the second band (GPS L2, GLONASS L2, Galileo E5b, BeiDou B2I),
    one row per satellite as the first band's, NaN where that satellite has no
    second-band observation.  Their model is the first band's with ``wavelength_f2_m``,
    the ionosphere scaled by ``(f1 / f2)^2`` and the satellite's own group delay between
    the bands left in (as in raw data: ``sat_clock_m`` is the first band's clock).
    """

    t_gps_s: float  # true GPS time of reception (receiver clock error is in the observables)
    vehicle: str  # "uav" | "ugv"
    epoch_seq: int
    sat_ids: tuple[str, ...]
    pseudorange_m: np.ndarray  # (N,)
    carrier_cycles: np.ndarray  # (N,) L1 carrier phase, cycles
    doppler_hz: np.ndarray  # (N,) L1 Doppler, Hz (positive when approaching)
    cn0_dbhz: np.ndarray  # (N,)
    wavelength_m: np.ndarray  # (N,) carrier wavelength (GLONASS FDMA differs per channel)
    lock: np.ndarray  # (N,) bool: phase tracked continuously since the previous epoch
    slip: np.ndarray  # (N,) bool: a cycle slip / loss of lock was flagged at this epoch
    sat_pos_ecef_m: np.ndarray  # (N, 3) broadcast satellite position at transmit time
    sat_vel_ecef_mps: np.ndarray  # (N, 3)
    sat_clock_m: np.ndarray  # (N,) c * broadcast satellite clock offset
    pseudorange_f2_m: np.ndarray | None = None  # (N,) second band (class docstring)
    carrier_f2_cycles: np.ndarray | None = None
    doppler_f2_hz: np.ndarray | None = None
    cn0_f2_dbhz: np.ndarray | None = None
    wavelength_f2_m: np.ndarray | None = None
    lock_f2: np.ndarray | None = None
    slip_f2: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.sat_ids)

    @property
    def dual_frequency(self) -> bool:
        """The epoch carries second-band arrays."""
        return self.wavelength_f2_m is not None


@dataclass(frozen=True, slots=True, eq=False)
class StandaloneFix:
    """A receiver's own least-squares fix (what GPS_RAW_INT carries)."""

    t_gps_s: float
    vehicle: str
    fix_type: int  # GPS_FIX_TYPE: 0/1 none, 2 2D, 3 3D
    pos_ecef_m: np.ndarray  # (3,)
    vel_ecef_mps: np.ndarray  # (3,)
    clock_bias_m: float
    pdop: float
    hdop: float
    vdop: float
    hacc_m: float
    vacc_m: float
    sat_ids_used: tuple[str, ...] = ()
    num_sats: int = -1  # satellites used; -1 derives it from sat_ids_used (GPS_RAW_INT has
    # only the count, so a decoded fix carries the count and no ids)
    clock_drift_mps: float = float("nan")  # from the Doppler solution, when it was made

    def __post_init__(self) -> None:
        if self.num_sats < 0:
            object.__setattr__(self, "num_sats", len(self.sat_ids_used))


@dataclass(frozen=True, slots=True, eq=False)
class UwbRange:
    """One UWB range from the UAV's radio to the UGV's radio (the anchor), as RANGING_BEACON.

    ``anchor_pos_ecef_m`` is the UGV's position *as the UGV knew it* at ranging time (its own
    fix), with that fix's accuracy; ``range_sigma_m`` is the accuracy the radio states for
    the range (RANGING_BEACON's ``range_accuracy``: the simulator states the paper's
    conservative 5 cm whatever the channel).  What the radio reports of the signal, as a
    DW1000/DW3000 does: the total received power ``rx_power_dbm`` and the first path's
    ``fp_power_dbm`` (dBm; NaN when the radio gives none).  A blocked direct path lowers
    the first path against the total; whether the path was blocked is known only to the
    simulator."""

    t_gps_s: float
    range_m: float
    range_sigma_m: float
    anchor_pos_ecef_m: np.ndarray  # (3,)
    anchor_hacc_m: float
    anchor_vacc_m: float
    anchor_id: int = 2
    rx_power_dbm: float = math.nan
    fp_power_dbm: float = math.nan


@dataclass(frozen=True, slots=True, eq=False)
class VehicleState:
    """A vehicle's reported state (the UGV's GLOBAL_POSITION_INT + HEARTBEAT)."""

    t_gps_s: float
    vehicle: str  # "ugv" | "uav"
    pos_ecef_m: np.ndarray  # (3,) the vehicle's own estimate
    vel_ecef_mps: np.ndarray  # (3,)
    mode: str = "HOLD"  # "MANUAL" | "HOLD" | "GUIDED"
    armed: bool = False
    target_pos_ecef_m: np.ndarray | None = None


@dataclass(frozen=True, slots=True, eq=False)
class AttitudeReport:
    """A vehicle autopilot's own attitude estimate (MAVLink ATTITUDE: its AHRS), Euler angles
    of the body (FRD) against the local NED frame, with the accuracy the navigator assumes
    for it at start-up (tilt and heading 1-sigma)."""

    t_gps_s: float
    vehicle: str
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    tilt_sigma_rad: float = 0.035  # ~2 deg
    heading_sigma_rad: float = 0.087  # ~5 deg (magnetometer heading)


@dataclass(frozen=True, slots=True, eq=False)
class Truth:
    """Simulator truth for one vehicle (clearly marked; never fed to the filter)."""

    t_gps_s: float
    vehicle: str
    pos_ecef_m: np.ndarray  # (3,)
    vel_ecef_mps: np.ndarray  # (3,)
    q_b2e_wxyz: np.ndarray  # (4,)
    clock_bias_m: float = 0.0
    clock_drift_mps: float = 0.0


Event = ImuSample | GnssEpoch | StandaloneFix | UwbRange | VehicleState | AttitudeReport | Truth


@dataclass(frozen=True, slots=True, eq=False)
class UgvGoto:
    """Command: drive the UGV toward ``target_pos_ecef_m`` (GUIDED mode)."""

    t_gps_s: float
    target_pos_ecef_m: np.ndarray  # (3,)
    epoch_seq: int = -1  # the GNSS epoch this command answers (lockstep handshake)


@dataclass(frozen=True, slots=True)
class UgvHold:
    """Command: hold position (no new target this epoch)."""

    t_gps_s: float
    epoch_seq: int = -1


Command = UgvGoto | UgvHold


@dataclass(frozen=True, slots=True, eq=False)
class NavSolution:
    """The companion's UAV solution at one GNSS epoch (what COOPNAV_NAV_SOLUTION carries).

    ``pos_cov_enu_m2`` is the 3x3 position covariance in the local ENU frame at the
    solution (the navigator's ``NavSnapshot.pos_cov_enu_m2``); ``num_sats_*`` count the
    satellites fused and gated this epoch; ``uwb_*`` and ``pdop_aug`` are NaN when no range
    was fused or tested this epoch.

    The relative solution to the UGV (the navigator's differential fusion): ``fix_state``
    one of :data:`~coopnav_mav.core.enums.FIX_STATES` (``single``: no double differences
    this epoch), ``fix_ratio`` the ratio test's statistic (NaN when no search ran),
    ``fixed_count`` the double-difference ambiguities fixed, ``baseline_enu_m`` the UAV's
    position less the UGV's in the local ENU frame at the solution (NaN when single)."""

    t_gps_s: float
    epoch_seq: int
    pos_ecef_m: np.ndarray  # (3,)
    vel_ecef_mps: np.ndarray  # (3,)
    pos_cov_enu_m2: np.ndarray  # (3, 3)
    clock_bias_m: float = 0.0
    pdop_gnss: float = math.nan
    pdop_aug: float = math.nan
    num_sats_used: int = 0
    num_sats_gated: int = 0
    uwb_residual_m: float = math.nan
    uwb_test_ratio: float = math.nan
    health: NavHealth = NavHealth(0)
    fix_state: str = "single"
    fix_ratio: float = math.nan
    fixed_count: int = 0
    baseline_enu_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))


@dataclass(frozen=True, slots=True, eq=False)
class PlannerStatus:
    """The planner's decision at one epoch (what COOPNAV_PLANNER_STATUS carries).

    ``strategy`` is one of :data:`coopnav_mav.core.enums.STRATEGIES`;
    ``target_pos_ecef_m`` is None when the planner gave no target."""

    t_gps_s: float
    epoch_seq: int
    strategy: str
    target_pos_ecef_m: np.ndarray | None  # (3,)
    keepout_radius_m: float
    predicted_pdop: float = math.nan
    keepout_active: bool = False


@dataclass(frozen=True, slots=True)
class SimStatus:
    """coopnav-sim's clock state (COOPNAV_SIM_STATUS): in lockstep, ``waiting`` for epoch
    ``epoch_seq`` is the simulator's word that every event of that epoch has been sent on
    the link it came on -- the feed's epoch rule (:mod:`coopnav_mav.core.epochs`); an
    in-process driver gives the same word (:func:`coopnav_mav.core.feed.drive`)."""

    t_gps_s: float
    epoch_seq: int
    clock: str  # one of SIM_CLOCKS: "realtime" | "lockstep"
    state: str  # one of SIM_STATES: "running" | "waiting" | "finished"
    timeout_s: float = 0.0


@dataclass(frozen=True, slots=True, eq=False)
class SatStates:
    """Satellite states from an orbit source at one instant (struct of arrays).

    ``valid[i]`` is False where no ephemeris covers the instant (its row is NaN)."""

    t_gps_s: float
    sat_ids: tuple[str, ...]
    pos_ecef_m: np.ndarray  # (N, 3) in the ECEF frame of t_gps_s
    vel_ecef_mps: np.ndarray  # (N, 3)
    clk_bias_s: np.ndarray  # (N,) satellite clock offset dt_sv (relativistic term included)
    clk_drift_sps: np.ndarray  # (N,)
    valid: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
