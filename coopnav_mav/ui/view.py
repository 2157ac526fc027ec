"""The dashboard's data contract: what the companion app fills, what :mod:`.dashboard` draws.

A :class:`DashboardView` holds only plain, immutable values (floats, ints, str, bools and
tuples of them, in frozen dataclasses): no numpy arrays, no references into the navigator.
The producer builds one per epoch in its own thread and hands it over; the render thread
reads it without a lock.  Every field has a default, so a view made before start-up (or one
the app fills only in part) renders: an unknown number is ``nan`` (drawn as "—"), unknown
truth is ``None``.

Frames and units (the names carry them):

* ENU: east/north/up metres in the companion's local frame (``LocalFrame``, origin fixed at
  start-up); a 3-tuple ``(e, n, u)``.  ``lat_deg``/``lon_deg`` are geodetic degrees (WGS-84),
  ``h_m`` the ellipsoidal height (no geoid anywhere in coopnav).
* Errors are estimate minus truth (ENU, m); sigmas are the square roots of the diagonal of
  the ENU position covariance (m).
* Test ratios follow the filter's gate (ArduPilot's ``testRatio``):
  ``ratio = y^2 / (S * gate)``, accepted when ``ratio <= 1``.
* Times: ``t_gps_s`` continuous GPS seconds (``coopnav_mav.core.gnss_time``; drawn as the
  UTC clock time); ages, elapsed times and periods in seconds; rates in Hz; C/N0 in dB-Hz.
* Unknown states: a UGV ``mode`` of "" and ``armed`` None until the UGV has reported them
  (drawn as "unknown", never as a default that looks like news).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

NAN = math.nan
Vec3 = tuple[float, float, float]
NAN3: Vec3 = (NAN, NAN, NAN)

SatState = Literal["used", "gated", "unused"]
SAT_USED: SatState = "used"  # in the last update
SAT_GATED: SatState = "gated"  # tracked, rejected by the innovation gate
SAT_UNUSED: SatState = "unused"  # tracked, not used (masked, no ephemeris, below cut-off...)

HISTORY_LEN = 60  # PDOP samples the app keeps (one per GNSS epoch: a minute at 1 Hz)
PATH_POINTS_MAX = 200  # UGV path points the app keeps (after decimation)


@dataclass(frozen=True)
class UavView:
    """The UAV's estimate.

    ``lat_deg``, ``lon_deg`` (deg), ``h_m`` (ellipsoidal, m); ``pos_enu_m`` (m) and
    ``vel_enu_mps`` (m/s) in the local ENU frame; ``sigma_enu_m`` the 1-sigma position
    uncertainty E/N/U (m); ``err_enu_m`` estimate minus truth E/N/U (m), ``None`` when the
    truth is not known (always, against real vehicles)."""

    lat_deg: float = NAN
    lon_deg: float = NAN
    h_m: float = NAN
    pos_enu_m: Vec3 = NAN3
    vel_enu_mps: Vec3 = NAN3
    sigma_enu_m: Vec3 = NAN3
    err_enu_m: Vec3 | None = None


@dataclass(frozen=True)
class DopView:
    """PDOP of the UAV's geometry: GNSS only, and augmented by the UWB range to the UGV
    (dimensionless; ``inf`` when the geometry gives no fix).  The histories are the last
    values, oldest first (at most :data:`HISTORY_LEN` are drawn)."""

    pdop_gnss: float = NAN
    pdop_aug: float = NAN
    pdop_gnss_history: tuple[float, ...] = ()
    pdop_aug_history: tuple[float, ...] = ()


@dataclass(frozen=True)
class SatView:
    """One tracked satellite of the UAV's last epoch: ``sat_id`` ("G05", "E11"...),
    azimuth/elevation (deg), ``cn0_dbhz`` (dB-Hz), ``state`` (:data:`SAT_USED`,
    :data:`SAT_GATED` or :data:`SAT_UNUSED`) and the pseudorange ``code_test_ratio``
    (``nan``: not tested)."""

    sat_id: str
    az_deg: float = NAN
    el_deg: float = NAN
    cn0_dbhz: float = NAN
    state: SatState = SAT_UNUSED
    code_test_ratio: float = NAN


@dataclass(frozen=True)
class UwbView:
    """The last UWB range UAV-UGV (m), its prior innovation ``residual_m`` (measured minus
    predicted, m) and ``test_ratio``; counters since start: ``used`` (fused), ``rejected``
    (gated or refused)."""

    range_m: float = NAN
    residual_m: float = NAN
    test_ratio: float = NAN
    used: int = 0
    rejected: int = 0


@dataclass(frozen=True)
class RtkView:
    """The relative solution to the UGV at the last epoch: ``fix_state`` (``single``: no
    double differences, ``float``, ``fixed``), the ratio test's ``ratio``, the
    ``fixed_count`` of double-difference ambiguities fixed and the ``baseline_enu_m`` (m,
    UAV minus UGV, local ENU; ``None`` when single)."""

    fix_state: str = "single"
    ratio: float = NAN
    fixed_count: int = 0
    baseline_enu_m: Vec3 | None = None


@dataclass(frozen=True)
class UgvView:
    """A UGV: ``name`` ("UGV", "UGV 2"...), ``pos_enu_m`` (m, local ENU), the commanded
    ``target_enu_m`` (``None``: no target, holding), its autopilot ``mode`` name ("GUIDED",
    "HOLD"... empty: unknown), ``armed`` (None: unknown), ``keepout_clearance_m`` =
    horizontal distance from the UAV minus the keep-out radius (m; negative: inside the
    circle), and ``path_enu_m``, its recent positions (oldest first, decimated by the app to
    at most :data:`PATH_POINTS_MAX`)."""

    pos_enu_m: Vec3 = NAN3
    target_enu_m: Vec3 | None = None
    mode: str = ""
    armed: bool | None = None
    keepout_clearance_m: float = NAN
    path_enu_m: tuple[Vec3, ...] = ()
    name: str = "UGV"


@dataclass(frozen=True)
class LinkView:
    """One MAVLink link ("UAV", "UGV"...): received ``rate_hz`` (messages/s),
    ``last_seen_age_s`` (s since the last valid frame), ``bad`` (frames dropped: CRC,
    garbled, NaN fields...) and ``lost`` (sequence gaps) counts since start."""

    name: str
    rate_hz: float = NAN
    last_seen_age_s: float = NAN
    bad: int = 0
    lost: int = 0


@dataclass(frozen=True)
class HealthView:
    """The filter's health flags (the navigator's ``health`` mapping, plus ``stale``: no
    GNSS epoch for too long, the solution is coasting) and, in a simulation, its two-sided
    consistency against the truth."""

    initialised: bool = False
    predict_only: bool = False
    few_sats: bool = False
    uwb_active: bool = False
    stale: bool = False
    # against the simulator's truth, over the last minute (NaN / "" without truth): the
    # mean NEES, mean|e|^2 / mean tr(P), and what it says (consistent, over-cautious,
    # over-confident: coopnav_mav.core.consistency)
    nees_mean: float = NAN
    nees_ratio: float = NAN
    consistency: str = ""


@dataclass(frozen=True)
class DashboardView:
    """Everything the dashboard shows, at one instant.

    * ``t_gps_s`` (s, continuous GPS time of the last epoch: drawn as UTC), ``flight_s`` (s
      of the vehicles' time since the first epoch), ``elapsed_s`` (s of wall time since
      the app started);
    * ``site``: where the vehicles are, when the app knows ("building at ..."; "" else);
    * ``status``: one free line of text (the app's latest news: "running", "UGV link lost"...);
    * ``strategy``: the planner's strategy ("none", "greedy", "regional", "feasible");
    * ``keepout_radius_m`` (m): the keep-out circle about the UAV (horizontal);
    * ``uav`` (:class:`UavView`), ``dop`` (:class:`DopView`), ``sats`` (a tuple of
      :class:`SatView`), ``uwb`` (:class:`UwbView`), ``ugv`` (:class:`UgvView`) and
      ``more_ugvs`` (any further UGVs), ``links`` (a tuple of :class:`LinkView`),
      ``health`` (:class:`HealthView`), ``rtk`` (:class:`RtkView`).
    """

    t_gps_s: float = NAN
    elapsed_s: float = NAN
    flight_s: float = NAN
    site: str = ""
    status: str = "starting"
    strategy: str = ""
    keepout_radius_m: float = NAN
    uav: UavView = field(default_factory=UavView)
    dop: DopView = field(default_factory=DopView)
    sats: tuple[SatView, ...] = ()
    uwb: UwbView = field(default_factory=UwbView)
    ugv: UgvView = field(default_factory=UgvView)
    links: tuple[LinkView, ...] = ()
    health: HealthView = field(default_factory=HealthView)
    rtk: RtkView = field(default_factory=RtkView)
    more_ugvs: tuple[UgvView, ...] = ()

    @property
    def ugvs(self) -> tuple[UgvView, ...]:
        """Every UGV, the first (``ugv``) first."""
        return (self.ugv, *self.more_ugvs)


def decimate_path(points: Sequence[Vec3], max_points: int = PATH_POINTS_MAX) -> tuple[Vec3, ...]:
    """At most ``max_points`` of ``points``, evenly spaced by index, always keeping the
    first and the last (the newest): what the app passes as ``UgvView.path_enu_m``."""
    n = len(points)
    if n <= max_points:
        return tuple(points)
    if max_points < 2:
        return tuple(points[-max_points:]) if max_points > 0 else ()
    step = (n - 1) / (max_points - 1)
    return tuple(points[round(i * step)] for i in range(max_points))
