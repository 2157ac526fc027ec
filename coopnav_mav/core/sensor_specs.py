"""Sensor error specifications shared by the simulator (which draws errors from them) and the
filter (which models them).  Defaults are the paper's values where it gives them
(Sivaneri & Gross; see ``docs/architecture.md``) and typical datasheet values otherwise.

Noise densities follow Groves (2013) ch. 4: white-noise PSD as a root density
(``*_rthz``), bias instability as a first-order Gauss-Markov process with steady-state sigma
and correlation time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MULTIPATH_EL_MODELS = ("cos-el", "none")
"""How multipath depends on elevation: ``cos-el`` scales the zero-elevation sigma by
``cos(el)`` (the paper's SatNav toolbox), ``none`` gives every satellite the same sigma."""


def multipath_scale(model: str, el_rad) -> np.ndarray:
    """Factor on the zero-elevation multipath sigma at elevation ``el_rad`` (module doc)."""
    el = np.asarray(el_rad, dtype=float)
    if model == "cos-el":
        return np.cos(np.clip(el, 0.0, math.pi / 2))
    if model == "none":
        return np.ones_like(el)
    raise ValueError(f"unknown multipath model {model!r} (choose from {MULTIPATH_EL_MODELS})")


NOISE_EL_MODELS = ("inv-sin-el", "none")
"""How white receiver noise depends on elevation: ``inv-sin-el`` scales the zenith sigma by
``1 / sin(el)`` (floored at ``sin(el) = MIN_SIN_EL``), the elevation weighting of the
Bernese software and of RTKLIB (``sigma^2 = a^2 + b^2 / sin^2(el)`` with ``a = 0``): the
signal's C/N0 falls toward the horizon (antenna gain, longer path), and a phase-locked
loop's thermal jitter grows as ``1 / sqrt(C/N0)``; ``none`` keeps the zenith sigma."""

MIN_SIN_EL = 0.1
"""Floor of ``sin(el)`` in :func:`noise_scale` (a 10x zenith sigma at 5.7 deg and below)."""


def noise_scale(model: str, el_rad) -> np.ndarray:
    """Factor on a zenith white-noise sigma at elevation ``el_rad`` (see
    :data:`NOISE_EL_MODELS`)."""
    el = np.asarray(el_rad, dtype=float)
    if model == "inv-sin-el":
        return 1.0 / np.maximum(np.sin(el), MIN_SIN_EL)
    if model == "none":
        return np.ones_like(el)
    raise ValueError(f"unknown noise model {model!r} (choose from {NOISE_EL_MODELS})")


PHASE_MULTIPATH_BOUND_CYCLES = 0.25
"""Largest carrier-phase multipath error, in cycles: one reflection of relative amplitude
``a < 1`` shifts the phase by ``atan(a sin t / (1 + a cos t))``, at most ``asin(a)``, under
a quarter cycle (Braasch, "Multipath", ch. 15 of Teunissen & Montenbruck (eds.), Springer
Handbook of GNSS, 2017; Misra & Enge, GPS: Signals, Measurements and Performance, 2nd ed.
2006, ch. 5: "never more than a quarter cycle, typically about 1 cm")."""


@dataclass(frozen=True, slots=True)
class ImuSpec:
    """IMU error model, per axis.

    measured = (1 + scale) * true + bias_const + bias_gm(t) + white
    with bias_gm a first-order Gauss-Markov process
    ``b[k+1] = exp(-dt/tau) b[k] + sigma*sqrt(1-exp(-2dt/tau)) w[k]``.
    """

    name: str = "consumer-mems"
    accel_bias_const_sigma_mps2: float = 0.02  # turn-on bias, ~2 mg
    accel_bias_instab_sigma_mps2: float = 5e-4  # ~50 ug
    accel_bias_tau_s: float = 300.0
    accel_vrw_mps_rthz: float = 2e-3  # velocity random walk, (m/s)/sqrt(s) ~ 0.12 m/s/sqrt(h)
    accel_scale_sigma: float = 1e-3  # 1000 ppm
    gyro_bias_const_sigma_rps: float = 5e-4  # ~100 deg/h (after factory calibration)
    gyro_bias_instab_sigma_rps: float = 2e-5  # ~4 deg/h
    gyro_bias_tau_s: float = 300.0
    gyro_arw_rps_rthz: float = 1.5e-4  # angle random walk, rad/sqrt(s) ~ 0.5 deg/sqrt(h)
    gyro_scale_sigma: float = 1e-3


IMU_PRESETS: dict[str, ImuSpec] = {
    "consumer-mems": ImuSpec(),
    "tactical": ImuSpec(
        name="tactical",
        accel_bias_const_sigma_mps2=1e-2 * 0.98,  # 1 mg
        accel_bias_instab_sigma_mps2=5e-5 * 9.8,  # 50 ug
        accel_bias_tau_s=600.0,
        accel_vrw_mps_rthz=5e-4,  # 0.03 m/s/sqrt(h)
        accel_scale_sigma=1e-4,
        gyro_bias_const_sigma_rps=4.85e-6,  # 1 deg/h
        gyro_bias_instab_sigma_rps=4.85e-7,  # 0.1 deg/h
        gyro_bias_tau_s=600.0,
        gyro_arw_rps_rthz=1.45e-5,  # 0.05 deg/sqrt(h)
        gyro_scale_sigma=1e-4,
    ),
    "perfect": ImuSpec(
        name="perfect",
        accel_bias_const_sigma_mps2=0.0,
        accel_bias_instab_sigma_mps2=0.0,
        accel_vrw_mps_rthz=0.0,
        accel_scale_sigma=0.0,
        gyro_bias_const_sigma_rps=0.0,
        gyro_bias_instab_sigma_rps=0.0,
        gyro_arw_rps_rthz=0.0,
        gyro_scale_sigma=0.0,
    ),
}


@dataclass(frozen=True, slots=True)
class ClockSpec:
    """Receiver clock: two-state random walk (Groves 9.4.2.2), TCXO by default.

    bias' = drift + w_b,  drift' = w_d, with PSDs ``q_bias_m2ps`` and ``q_drift_m2ps3``
    (c^2*h0/2 and c^2*2*pi^2*h_-2 with h0 = 2e-19, h_-2 = 2e-20)."""

    q_bias_m2ps: float = 0.009
    q_drift_m2ps3: float = 0.0355
    init_bias_sigma_m: float = 3e4  # ~100 us
    init_drift_sigma_mps: float = 30.0  # ~1e-7 s/s


@dataclass(frozen=True, slots=True)
class GnssNoiseSpec:
    """Per-satellite observation errors of one receiver.

    Multipath: first-order Gauss-Markov per satellite on code (``mp_sigma_m``,
    ``mp_tau_s``; the paper's canyon: 8 m, 120 s) and on phase (``mp_phase_sigma_m``), the
    sigmas being zero-elevation values scaled by :func:`multipath_scale` of ``mp_el_model``
    (``cos-el`` by default, as the paper's SatNav toolbox).  The phase multipath is bounded
    by a quarter cycle (:data:`PHASE_MULTIPATH_BOUND_CYCLES`); its defaults are the
    textbook ones: about 1 cm where reflections are strong (``challenged``: 1 cm at the
    horizon, 7 mm at 45 deg; Misra & Enge 2006 ch. 5), a few millimetres in the open
    (``open-sky``: 5 mm at the horizon; post-fit phase residuals below 5 mm at good sites,
    Yunck, Rev. Geophys. 1995 suppl.).

    White carrier-phase noise: ``phase_sigma_m`` at zenith times :func:`noise_scale` of
    ``phase_el_model`` (``inv-sin-el``): 1 mm at zenith, 2 mm at 30 deg, 5.8 mm at 10 deg.
    A millimetre is the order of a PLL's thermal jitter at a good C/N0 (``lambda / 2 pi *
    sqrt(B / (C/N0))``: 0.5 mm at 45 dB-Hz and a 10 Hz loop; Kaplan & Hegarty,
    Understanding GPS, 2nd ed. 2006, sec. 5.6) and the phase noise Misra & Enge (ch. 5)
    give.  A second frequency has the same noise and multipath in cycles (metres scaled by
    its wavelength) and the same code errors in metres.

    Broadcast ephemeris: orbit error per radial/along-track/cross-track axis
    (``orbit_error_rac_m``) and satellite-clock error (``sat_clock_error_m``), RMS.  The
    defaults, 0.3/1.2/0.7 m and 0.5 m, are GPS's broadcast-minus-precise figures of
    Montenbruck, Steigenberger & Hauschild (GPS Solutions 19, 2015, "Broadcast versus
    precise ephemerides: a multi-GNSS perspective"; global SISRE ~0.6 m), and match what the
    project's own test data show: brdc1820.10n against IGS final orbits 1.87 m 3D RMS
    (2010), BRDM00DLR against CODE rapid 0.8-1.5 m (2023).  What a user on the ground sees
    along its line of sight is :attr:`sisre_m` (Montenbruck et al. 2018's GPS weights)."""

    code_sigma_m: float = 0.5
    phase_sigma_m: float = 0.001
    phase_el_model: str = "inv-sin-el"
    doppler_sigma_hz: float = 0.1
    mp_sigma_m: float = 8.0
    mp_tau_s: float = 120.0
    mp_phase_sigma_m: float = 0.01
    mp_el_model: str = "cos-el"
    orbit_error_rac_m: tuple[float, float, float] = (0.3, 1.2, 0.7)
    sat_clock_error_m: float = 0.5
    iono: bool = False  # Klobuchar off by default: the paper does not name it
    tropo: bool = True

    def __post_init__(self) -> None:
        # here, not in one loader: the scenario, the companion's TOML and code all build it
        sigmas = (self.code_sigma_m, self.phase_sigma_m, self.mp_sigma_m, self.mp_phase_sigma_m,
                  self.sat_clock_error_m, *self.orbit_error_rac_m)  # fmt: skip
        if not (self.mp_tau_s > 0 and min(sigmas) >= 0):
            raise ValueError("sigmas must be >= 0 and mp_tau_s > 0")
        if self.mp_el_model not in MULTIPATH_EL_MODELS:
            raise ValueError(
                f"mp_el_model: unknown {self.mp_el_model!r} "
                f"(choose from {', '.join(MULTIPATH_EL_MODELS)})"
            )
        if self.phase_el_model not in NOISE_EL_MODELS:
            raise ValueError(
                f"phase_el_model: unknown {self.phase_el_model!r} "
                f"(choose from {', '.join(NOISE_EL_MODELS)})"
            )

    def phase_noise_sigma_m(self, el_rad) -> np.ndarray:
        """White carrier-phase sigma (m) at elevation ``el_rad`` (class docstring)."""
        return self.phase_sigma_m * noise_scale(self.phase_el_model, el_rad)

    @property
    def sisre_m(self) -> float:
        """Line-of-sight signal-in-space range error (m): ``sqrt(w_R^2 R^2 + w_AC^2 (A^2 +
        C^2) + clk^2)`` with GPS's ``w_R = 0.98``, ``w_AC^2 = 1/49``."""
        r, a, c = self.orbit_error_rac_m
        return math.sqrt((0.98 * r) ** 2 + (a * a + c * c) / 49.0 + self.sat_clock_error_m**2)

    @property
    def ure_m(self) -> float:
        """A user-range error for fix accuracies (hacc = URE * HDOP): code noise, multipath
        at 45 deg elevation and the SISRE, in quadrature."""
        mp = self.mp_sigma_m * float(multipath_scale(self.mp_el_model, math.radians(45.0)))
        return math.sqrt(self.code_sigma_m**2 + mp * mp + self.sisre_m**2)


OPEN_SKY_GNSS = GnssNoiseSpec(mp_sigma_m=0.3, mp_tau_s=30.0, mp_phase_sigma_m=0.005)

GNSS_PRESETS: dict[str, GnssNoiseSpec] = {"challenged": GnssNoiseSpec(), "open-sky": OPEN_SKY_GNSS}
"""The receivers' skies by name (a ``preset`` in scenario and companion TOML files)."""


@dataclass(frozen=True, slots=True)
class UwbSpec:
    """UWB radio ranging error (Time Domain P410 as the paper measured it) and what the radio
    reports of its signal (a DW1000/DW3000-style receiver).

    range = truth + bias + N(0, sigma^2); bias/sigma depend on LOS/NLOS; with probability
    ``outlier_prob`` an outlier of +-``outlier_m`` is added.  ``bias_state_sigma_m`` (the
    filter's side): a pair of radios' own constant offset -- antenna delays, a persistent
    NLOS path -- carried as a state per anchor with this prior sigma (0: none; the P410 pair
    of the paper is calibrated, so its known LOS/NLOS biases are modelled instead).

    Signal report: the total received power and the first path's power (dBm), the two
    estimates a DW1000 gives (its user manual, 4.7.1-4.7.2: ``RX = 10 log10(C 2^17 / N^2) -
    A``, ``FP = 10 log10((F1^2 + F2^2 + F3^2) / N^2) - A`` from the channel impulse
    response's accumulator, ``A`` 113.8 dB at a 16 MHz PRF).  The total follows free space
    from ``tx_power_dbm`` (the FCC's -41.3 dBm/MHz over 500 MHz) at ``carrier_hz`` (the
    P410's centre frequency, what RANGING_BEACON's ``carrier_freq`` says) with ``shadowing_db`` of log-normal fading, and loses ``nlos_loss_db`` more through a
    building; the first path lies below it by ``RX - FP``, about ``fp_deficit_los_db`` in
    line of sight (the direct path carries most of the energy) and ``fp_deficit_nlos_db``
    when the direct path is blocked (Decawave's APS006: ``RX - FP`` below 6 dB is likely
    LOS, above 10 dB likely NLOS), each with its sigma; each report carries
    ``power_noise_db`` of white noise.  The filter judges NLOS from ``RX - FP`` with these
    two distributions and the prior ``nlos_prior``
    (:func:`coopnav_mav.core.models.uwb_range.nlos_probability`)."""

    nlos_bias_m: float = 0.061
    nlos_sigma_m: float = 0.028
    los_bias_m: float = 0.0
    los_sigma_m: float = 0.028
    filter_sigma_m: float = 0.05  # what the paper's filter assumes
    bias_state_sigma_m: float = 0.0
    outlier_prob: float = 0.0
    outlier_m: float = 5.0
    max_range_m: float = 500.0
    tx_power_dbm: float = -14.3
    carrier_hz: float = 4.3e9
    shadowing_db: float = 2.0
    nlos_loss_db: float = 10.0
    fp_deficit_los_db: float = 2.5
    fp_deficit_los_sigma_db: float = 1.2
    fp_deficit_nlos_db: float = 10.0
    fp_deficit_nlos_sigma_db: float = 3.0
    power_noise_db: float = 0.5
    nlos_prior: float = 0.3
