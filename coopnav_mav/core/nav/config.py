"""The navigation filter's configuration: one frozen dataclass, the paper's values by default.

Sensor specifications (:mod:`coopnav_mav.core.sensor_specs`) describe the sensors; the
fields below say how the filter models them.  A TOML ``[nav]`` table maps onto these field
names one to one (``coopnav run --config``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from coopnav_mav.core.atmosphere import STD_REL_HUMIDITY
from coopnav_mav.core.ekf import CHI2_1DOF_P999
from coopnav_mav.core.enums import DIFFERENTIAL_MODES
from coopnav_mav.core.sensor_specs import (
    OPEN_SKY_GNSS,
    ClockSpec,
    GnssNoiseSpec,
    ImuSpec,
    UwbSpec,
)

MOTION_MODELS = ("ins", "pv")
MULTIPATH_MODES = ("gm", "inflate", "white")
PHASE_MULTIPATH_MODES = ("gm", "inflate", "white")
ORBIT_MODES = ("gm", "white", "off")
ANCHOR_MODES = ("gm", "white", "off")


@dataclass(frozen=True, slots=True)
class NavConfig:
    """Filter configuration (module docstring).

    * ``motion``: ``ins`` (strapdown on the IMU, the paper) or ``pv`` (no IMU: position and
      velocity driven by white acceleration of PSD ``pv_accel_psd_m2ps3``);
    * ``multipath_mode``/``phase_multipath_mode``: per-satellite Gauss-Markov states (``gm``),
      or white noise inflated to the long-run variance of an average (``inflate``), or plain
      white (``white``, the paper's naive model);
    * ``orbit_mode``: the broadcast orbit+clock error along the line of sight as a GM state
      per satellite (``gm``), white, or ignored;
    * ``uwb_anchor_mode``: the UGV's reported-position error as states (``gm``), as white
      range noise (``white``) or ignored (``off``); ``uwb_anchor_correlated`` uses the UGV's
      raw GNSS epoch and fix, when they are in the stream, to share orbit errors with the
      UAV's own states;
    * ``uwb_curv_tau_s``: how fast the UWB curvature state may wander (a Gauss-Markov time
      constant with the present curvature's sigma); ``uwb_curv_sigma_scale`` scales that
      sigma, ``uwb_turn_sigmas`` when a turn of the geometry restarts it (a *moments*
      track: fewer than four satellites when it starts); ``uwb_anchor_decorr_s``: how fast
      the anchor report's error along the line of sight may change beyond what its states
      carry (a *free* track's curvature wanders by ``2 sigma^2 / decorr`` per second with
      ``sigma`` the report's own accuracy; :mod:`coopnav_mav.core.nav.uwb`);
    * ``use_gnss`` False: a vehicle without a GNSS receiver (indoors): the filter starts
      from its own fix (a surveyed start, :func:`~coopnav_mav.core.nav.startup.fix_solution`),
      fuses no GNSS epoch, its range tracks are *moments* tracks (no satellites to tie them
      to, :mod:`coopnav_mav.core.nav.uwb`) and its epochs are its ranges' instants
      (:mod:`coopnav_mav.core.epochs`);
    * ``pv_vertical_scale``: the PV model's acceleration PSD on the local vertical, as a
      fraction of ``pv_accel_psd_m2ps3`` (0: a vehicle on a floor, which neither climbs
      nor, from the start, moves vertically);
    * ``min_sats_init``: satellites for a GNSS-only start; with UWB ranges the start needs
      four rows in all (satellites plus ranges);
    * ``code_sigma_scale``: factor on the receiver's code noise (3 for an iono-free
      combination of two codes);
    * ``mp_adapt_gain``: how fast the code innovations rescale the multipath sigma (a step
      on its log variance per epoch; 0: the spec's sigma, fixed;
      :mod:`coopnav_mav.core.nav.gnss`).

    Differential positioning between the vehicles (:mod:`coopnav_mav.core.nav.differential`):

    * ``differential``: ``auto`` -- double differences with the UGV's raw GNSS as a moving
      base at every epoch it arrives, integer ambiguities fixed -- or ``off`` (the
      single-receiver filter alone; the library's default, the app's ``--differential``
      defaults to ``auto``);
    * ``ar_ratio``, ``ar_min_success_rate``: the fix's ratio test and bootstrapped success
      rate (:mod:`coopnav_mav.core.rtk.ambiguity`); ``ar_hold``: fix-and-hold;
      ``ar_range_check``: a fix the epoch's UWB range disagrees with by more than 3 sigma is
      refused; ``ar_fixed_sigma_m``: a fixed baseline whose own 3-D sigma is larger is no
      fixed solution (kept float).
    """

    imu: ImuSpec = field(default_factory=ImuSpec)
    clock: ClockSpec = field(default_factory=ClockSpec)
    gnss: GnssNoiseSpec = field(default_factory=GnssNoiseSpec)
    uwb: UwbSpec = field(default_factory=UwbSpec)
    ugv_gnss: GnssNoiseSpec = OPEN_SKY_GNSS  # the anchor's receiver (its fix errors)
    vehicle: str = "uav"
    motion: str = "ins"
    pv_accel_psd_m2ps3: float = 1.0
    pv_vertical_scale: float = 1.0
    use_gnss: bool = True
    use_carrier: bool = True
    use_uwb: bool = True
    multipath_mode: str = "gm"
    phase_multipath_mode: str = "gm"
    orbit_mode: str = "gm"
    orbit_tau_s: float = 3.0 * 3600.0
    uwb_anchor_mode: str = "gm"
    uwb_anchor_correlated: bool = True
    anchor_tau_s: float = 3.0 * 3600.0
    anchor_stale_s: float = 30.0
    uwb_curv_tau_s: float = 30.0
    uwb_curv_sigma_scale: float = 1.0
    uwb_turn_sigmas: float = 1.0
    uwb_anchor_decorr_s: float = 5.0
    uwb_report_sigma_scale: float = 1.0
    uwb_tie_fraction: float = 0.3
    uwb_couple_fraction: float = 1.0
    uwb_nlos_innovation: bool = True
    gate_code_chi2: float = CHI2_1DOF_P999
    gate_phase_chi2: float = CHI2_1DOF_P999
    gate_uwb_chi2: float = CHI2_1DOF_P999
    min_sats_init: int = 4
    el_mask_rad: float = 0.0  # on top of the receiver's own tracking mask
    cov_step_s: float = 0.1
    rel_humidity: float = STD_REL_HUMIDITY
    tropo_sigma_m: float = 0.05  # humidity 0.2-0.9 against the assumed 0.5: ~3-4 cm of zwd
    tropo_q_m2ps: float = 1e-9
    init_pos_sigma_m: float = 100.0
    init_vel_sigma_mps: float = 0.5
    init_vel_sigma_unknown_mps: float = 5.0
    init_clock_sigma_m: float = 100.0
    init_tilt_sigma_rad: float = math.radians(2.0)
    init_heading_sigma_rad: float = math.radians(5.0)
    init_heading_unknown_sigma_rad: float = math.radians(30.0)
    heading_from_velocity_mps: float = 2.0
    amb_init_sigma_m: float = 30.0
    scale_factor_noise: bool = True
    max_code_rejects: int = 3
    code_sigma_scale: float = 1.0
    mp_adapt_gain: float = 0.05
    # differential positioning between the vehicles (docstring; nav/differential.py)
    differential: str = "off"
    ar_ratio: float = 3.0
    ar_min_success_rate: float = 0.99
    ar_hold: bool = True
    ar_range_check: bool = True
    ar_fixed_sigma_m: float = 0.05

    def __post_init__(self) -> None:
        for name, val, allowed in (
            ("motion", self.motion, MOTION_MODELS),
            ("multipath_mode", self.multipath_mode, MULTIPATH_MODES),
            ("phase_multipath_mode", self.phase_multipath_mode, PHASE_MULTIPATH_MODES),
            ("orbit_mode", self.orbit_mode, ORBIT_MODES),
            ("uwb_anchor_mode", self.uwb_anchor_mode, ANCHOR_MODES),
            ("differential", self.differential, DIFFERENTIAL_MODES),
        ):
            if val not in allowed:
                raise ValueError(f"NavConfig.{name}: {val!r} is not one of {', '.join(allowed)}")
        for name in ("cov_step_s", "uwb_curv_tau_s", "uwb_anchor_decorr_s",
                     "pv_accel_psd_m2ps3", "code_sigma_scale", "ar_fixed_sigma_m"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"NavConfig.{name}: must be a finite number > 0, got {v!r}")
        v = self.pv_vertical_scale
        if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v <= 1.0):
            raise ValueError(f"NavConfig.pv_vertical_scale: must be a number in [0, 1], got {v!r}")
        if not (math.isfinite(self.mp_adapt_gain) and self.mp_adapt_gain >= 0):
            raise ValueError(
                f"NavConfig.mp_adapt_gain: must be a finite number >= 0, got {self.mp_adapt_gain!r}"
            )
        if not (math.isfinite(self.ar_ratio) and self.ar_ratio >= 1.0):
            raise ValueError(f"NavConfig.ar_ratio: must be a number >= 1, got {self.ar_ratio!r}")
        if not 0.0 <= self.ar_min_success_rate < 1.0:
            raise ValueError(
                f"NavConfig.ar_min_success_rate: must be in [0, 1), got {self.ar_min_success_rate!r}"
            )
        if not (isinstance(self.min_sats_init, int) and self.min_sats_init >= 4):
            raise ValueError(
                f"NavConfig.min_sats_init: must be an integer >= 4, got {self.min_sats_init!r}"
            )
