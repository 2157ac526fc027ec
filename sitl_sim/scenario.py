"""Scenarios: TOML files parsed into frozen dataclasses whose defaults are the paper's values.

``load_scenario(name_or_path, seed, **overrides)`` reads ``sitl_sim/scenarios/NAME.toml``
(presets ``urban-canyon`` -- the default --, ``building``, ``open-sky``) or a path to a
``.toml`` file, applies overrides (``"imu.preset"="tactical"``, ``uav__height_agl_m=40``,
``duration_s=60``; dotted or double-underscore names of nested fields) and *resolves* every
field left open from the seed, as the paper's Monte Carlo randomises its runs: origin
(lat, lon, height) and GPS start time (:func:`sitl_sim.sampling.draw_origin_time`, the time
rounded down to a whole GPS second; inside the navigation file's coverage when one is
given), the building's wall azimuth, the street heading, the surface humidity and the UGV's
start.  Any of them can be fixed in the file.  The result is a :class:`Scenario` with no
open fields; it round-trips through :meth:`Scenario.to_dict` / :func:`scenario_from_dict`.

TOML layout (every key optional; unknown keys are an error)::

    name = "building"          constellation = "gps" | "gnss" | "G,E"     nav_file = "x.rnx"
    duration_s = 600           imu_hz = 100   gnss_hz = 1   uwb_hz = 1
    frequencies = "L1" | "L1+L2"   # both receivers: the L1 band, or it and the second band
    lat_deg = 39.6  lon_deg = -79.9  h_m = 300  t_start_gps_s = 1.33e9  rel_humidity = 0.6
    [site]     mask = "building"  wall_az_deg = 90  wall_dist_m = 10 ...    (SiteSpec)
    [uav]      trajectory = "hover" | "loiter" | "racetrack"  height_agl_m = 30 ... (UavSpec)
    [imu]      preset = "consumer-mems" | "tactical" | "perfect", then any ImuSpec field
    [uav_gnss] preset = "challenged" | "open-sky", then any GnssNoiseSpec field
    [ugv_gnss] (same; "open-sky" by default)     [clock] ClockSpec   [uwb] UwbSpec
    [ugv]      start_enu_m = [80, 0]  max_step_m = 1.0  nav_tau_s = 5  fs_gcs_enable = true ...
    [ugv2]     a second UGV (the same keys; none by default)
    [map]      file = "site.geojson"  footprints_enu_m = [[[x, y], ...], ...]  heights_m = [..]
    [expect]   gnss_only_rms_3d_m = [lo, hi]  pdop_rms = [lo, hi]  runs = 8 ... (ExpectSpec)
    slips = [[120.0, "G05"]]   # (t_rel_s, sat_id) cycle slips injected on the UAV receiver
"""

from __future__ import annotations

import dataclasses
import functools
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from coopnav_mav.core import masks
from coopnav_mav.core.enums import UGV_MODES
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.orbits import nominal_for
from coopnav_mav.core.sensor_specs import (
    GNSS_PRESETS,
    IMU_PRESETS,
    OPEN_SKY_GNSS,
    ClockSpec,
    GnssNoiseSpec,
    ImuSpec,
    UwbSpec,
)
from coopnav_mav.core.sitemap import SiteMap
from coopnav_mav.core.types import Mission
from coopnav_mav.tomlconfig import ConfigError, coerce, from_dict, read_toml
from sitl_sim.errors import stream
from sitl_sim.receiver import FREQUENCIES
from sitl_sim.sampling import LAT_MAX_RAD, draw_origin_time
from sitl_sim.trajectory import Hover, Loiter, Racetrack, Trajectory, mission_of

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
PRESETS = ("urban-canyon", "building", "open-sky")
"""The scenarios that state their GNSS-only expectation (``[expect]``)."""
NAMED = (*PRESETS, "paper-building", "paper-canyon", "building-two-ugvs", "map-street")
"""Every scenario known by name (the paper's regime needs the repository's tests/data)."""
MAX_GNSS_HZ = 10.0


class ScenarioError(ConfigError):
    """A scenario file or override the user got wrong (one-line message)."""


@dataclass(frozen=True, slots=True)
class Building:
    """A box: convex footprint polygon (ENU metres, counter-clockwise) from the ground up to
    ``height_m``.  Used for UWB LOS/NLOS and, optionally, as UGV obstacles."""

    footprint_en_m: tuple[tuple[float, float], ...]
    height_m: float


def _box(center_en, along_unit, half_len, cross_unit, c0, c1) -> tuple[tuple[float, float], ...]:
    """Rectangle spanning ``[-half_len, half_len]`` along and ``[c0, c1]`` across, CCW."""
    ce, a, c = np.asarray(center_en, float), np.asarray(along_unit), np.asarray(cross_unit)
    pts = [ce + s * half_len * a + x * c for s, x in ((-1, c0), (1, c0), (1, c1), (-1, c1))]
    p = np.array(pts)
    area2 = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    if area2 < 0:
        p = p[::-1]
    return tuple((float(x), float(y)) for x, y in p)


@dataclass(frozen=True, slots=True)
class SiteSpec:
    """Where the UAV flies: the sky mask (``core.masks`` presets) and the matching buildings.

    ``building``: the wall is a vertical plane ``wall_dist_m`` from the UAV's nominal position
    toward azimuth ``wall_az_deg``; the mask blocks ``block_width_deg`` of azimuth centred on
    it below ``block_el_deg`` (the paper's Fig. 2 case).  The building behind the wall is
    ``building_depth_m`` deep, ``building_length_m`` long and as tall as the blocked
    elevation implies (``height = h_uav + wall_dist tan(block_el)``) unless given.
    ``urban-canyon``: a street of azimuth ``street_heading_deg`` through the origin between
    walls ``dist_right_m``/``dist_left_m`` from its axis, ``height_*_m`` tall, blocks
    ``building_depth_m`` deep and ``block_length_m`` long.  ``open-sky``: no buildings."""

    mask: str = "urban-canyon"
    el_min_deg: float = 10.0
    wall_az_deg: float | None = None
    wall_dist_m: float = 10.0
    block_width_deg: float = 180.0
    block_el_deg: float = 50.0
    building_height_m: float | None = None
    building_depth_m: float = 30.0
    building_length_m: float = 200.0
    street_heading_deg: float | None = None
    dist_right_m: float = 20.0
    dist_left_m: float = 20.0
    height_right_m: float = 45.0
    height_left_m: float = 45.0
    block_length_m: float = 1000.0

    def mask_at(self, rx_height_m: float) -> masks.Mask:
        """The static sky mask at the UAV's nominal height (the paper holds masks constant)."""
        el_min = np.radians(self.el_min_deg)
        if self.mask == "open-sky":
            return masks.preset("open-sky", el_min_rad=el_min)
        if self.mask == "building":
            return masks.preset(
                "building",
                wall_az_rad=np.radians(self.wall_az_deg or 0.0),
                width_rad=np.radians(self.block_width_deg),
                block_el_rad=np.radians(self.block_el_deg),
                el_min_rad=el_min,
            )
        return masks.preset(
            "urban-canyon",
            street_heading_rad=np.radians(self.street_heading_deg or 0.0),
            dist_right_m=self.dist_right_m,
            dist_left_m=self.dist_left_m,
            height_right_m=self.height_right_m,
            height_left_m=self.height_left_m,
            rx_height_m=rx_height_m,
            el_min_rad=el_min,
        )

    def buildings(self, uav_height_m: float) -> tuple[Building, ...]:
        if self.mask == "building":
            az = np.radians(self.wall_az_deg or 0.0)
            normal = np.array([np.sin(az), np.cos(az)])  # UAV -> wall
            along = np.array([normal[1], -normal[0]])
            h = self.building_height_m
            if h is None:
                h = uav_height_m + self.wall_dist_m * np.tan(np.radians(self.block_el_deg))
            d0 = self.wall_dist_m
            fp = _box(
                (0, 0), along, self.building_length_m / 2, normal, d0, d0 + self.building_depth_m
            )
            return (Building(fp, float(h)),)
        if self.mask == "urban-canyon":
            hd = np.radians(self.street_heading_deg or 0.0)
            axis = np.array([np.sin(hd), np.cos(hd)])
            right = np.array([np.cos(hd), -np.sin(hd)])
            half = self.block_length_m / 2
            dr, dl, dep = self.dist_right_m, self.dist_left_m, self.building_depth_m
            return (
                Building(_box((0, 0), axis, half, right, dr, dr + dep), float(self.height_right_m)),
                Building(
                    _box((0, 0), axis, half, right, -dl - dep, -dl), float(self.height_left_m)
                ),
            )
        return ()


@dataclass(frozen=True, slots=True)
class UavSpec:
    """The UAV's flight.  Positions are ENU metres about the origin (ground level).

    ``ahrs_*_sigma_deg``: the autopilot's own attitude estimate, reported each GNSS epoch
    (``AttitudeReport``, MAVLink ATTITUDE), errs by a constant drawn per run with these
    sigmas (roll/pitch, yaw) plus a tenth of them as white noise."""

    trajectory: str = "racetrack"
    center_en_m: tuple[float, float] = (0.0, 0.0)
    height_agl_m: float = 30.0
    height_amp_m: float = 2.0
    sway_m: float = 0.5
    sway_period_s: float = 20.0
    loiter_radius_m: float = 5.0
    loiter_period_s: float = 40.0
    racetrack_length_m: float = 200.0
    racetrack_width_m: float = 16.0
    lap_period_s: float = 80.0
    ahrs_tilt_sigma_deg: float = 0.5  # the autopilot's attitude error (ATTITUDE), per run
    ahrs_heading_sigma_deg: float = 2.0


@dataclass(frozen=True, slots=True)
class UgvSpec:
    """The UGV: start, motion, navigation solution, GCS failsafe and obstacles (ENU metres).

    ``start_enu_m`` is drawn from the seed when not given (``start_dist_m`` from the UAV,
    on the street for the canyon, on the open side for the building).  ``geofence_enu_m``
    is a tuple of polygons (each a tuple of (east, north) vertices) the UGV cannot enter;
    ``geofence_buildings`` adds the site's building footprints.

    Motion (:mod:`sitl_sim.ugv`): at most ``max_step_m`` per GNSS epoch toward the GUIDED
    target, steered on the UGV's own navigation solution; arrived (and holding) when the
    target is within ``arrive_tol_m`` of that solution, like Rover's ``WP_RADIUS`` (whose
    default is 2 m; 0.5 m suits the paper's 1 m steps).  ``nav_tau_s``: the time constant
    of the navigation solution's low-pass of the GNSS fix error (0: the raw fix).

    Failsafe, as ArduPilot Rover's GCS failsafe (only over MAVLink: an in-process world has
    no heartbeats): with ``fs_gcs_enable``, once a GCS/companion HEARTBEAT has been seen,
    no HEARTBEAT for ``fs_gcs_timeout_s`` (Rover's ``FS_GCS_TIMEOUT``, 5 s) raises the
    failsafe and ``fs_timeout_s`` later (``FS_TIMEOUT``, 1.5 s) the UGV switches to HOLD
    (``FS_ACTION`` 2).  Rover ships with ``FS_GCS_ENABLE`` 0; it is on here because a
    companion drives this UGV.

    Boot (``coopnav-sim`` only): ``initial_mode`` and ``initial_armed``, as a Rover boots
    (HOLD, disarmed: an operator or ``coopnav run --arm`` picks GUIDED and arms it).
    ``prearm_failure``: when not empty, arming is refused with STATUSTEXT
    ``"PreArm: <it>"`` and MAV_RESULT_FAILED, as a Rover whose arming check fails, until
    the parameter ``ARMING_CHECK`` is set to 0 or the arming is forced.  An in-process
    :class:`~sitl_sim.world.World` has no operator: its driver commands the UGV, which
    starts GUIDED and armed whatever these say."""

    start_enu_m: tuple[float, float] | None = None
    start_dist_m: tuple[float, float] = (75.0, 120.0)
    antenna_height_m: float = 0.5
    max_step_m: float = 1.0
    arrive_tol_m: float = 0.5
    nav_tau_s: float = 5.0
    fs_gcs_enable: bool = True
    fs_gcs_timeout_s: float = 5.0
    fs_timeout_s: float = 1.5
    geofence_enu_m: tuple[tuple[tuple[float, float], ...], ...] | None = None
    geofence_buildings: bool = False
    initial_mode: str = "HOLD"
    initial_armed: bool = False
    prearm_failure: str = ""


@dataclass(frozen=True, slots=True)
class MapSpec:
    """The site's map: building footprints with heights, beyond the site preset's own.

    ``file``: a GeoJSON file of footprints (WGS-84 longitude/latitude; ``height`` or
    ``building:levels`` properties, :mod:`coopnav_mav.mapfile`), relative to the scenario
    file; a map is a place, so the scenario's origin is its centroid unless ``lat_deg`` and
    ``lon_deg`` are given.  ``footprints_enu_m`` with ``heights_m``: footprints in the
    scenario's ENU frame (they move with a drawn origin).  The buildings are the UWB's
    obstacles, the UGV's too with ``ugv.geofence_buildings``, and with ``site.mask = "map"``
    the UAV's sky is what they leave of it from the trajectory's centre."""

    file: str | None = None
    footprints_enu_m: tuple[tuple[tuple[float, float], ...], ...] = ()
    heights_m: tuple[float, ...] = ()


@dataclass(frozen=True, slots=True)
class ExpectSpec:
    """What the scenario's GNSS-only navigation should give, the ``[expect]``
    table; the formula and the choice of runs are :mod:`sitl_sim.expect`'s, the derivation
    of each band is in its scenario file, and a slow test checks both.

    ``gnss_only_rms_3d_m``: ``[lo, hi]`` of the pooled 3D RMS error of the navigator
    without UWB over ``runs`` runs of ``duration_s`` (the first seeds from 0 whose median
    PDOP is at most ``max_pdop``).  ``pdop_rms``: ``[lo, hi]`` of those runs' RMS PDOP, the
    geometry the band was derived for.  Both empty (None): no expectation."""

    gnss_only_rms_3d_m: tuple[float, float] | None = None
    pdop_rms: tuple[float, float] | None = None
    runs: int = 8
    duration_s: float = 300.0
    max_pdop: float = 10.0


@dataclass(frozen=True, slots=True)
class Scenario:
    """A resolved scenario (see the module docstring).  Angles in degrees are config-edge
    values; use the ``*_rad`` properties inside the code."""

    name: str = "urban-canyon"
    description: str = ""
    seed: int = 0
    constellation: str = "gps"
    nav_file: str | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    h_m: float | None = None
    t_start_gps_s: float | None = None
    duration_s: float = 600.0
    imu_hz: float = 100.0
    gnss_hz: float = 1.0
    uwb_hz: float = 1.0
    frequencies: str = "L1"
    rel_humidity: float | None = None
    site: SiteSpec = field(default_factory=SiteSpec)
    uav: UavSpec = field(default_factory=UavSpec)
    imu: ImuSpec = field(default_factory=ImuSpec)
    uav_gnss: GnssNoiseSpec = field(default_factory=GnssNoiseSpec)
    ugv_gnss: GnssNoiseSpec = OPEN_SKY_GNSS
    clock: ClockSpec = field(default_factory=ClockSpec)
    uwb: UwbSpec = field(default_factory=UwbSpec)
    ugv: UgvSpec = field(default_factory=UgvSpec)
    ugv2: UgvSpec | None = None
    map: MapSpec = field(default_factory=MapSpec)
    expect: ExpectSpec = field(default_factory=ExpectSpec)
    slips: tuple[tuple[float, str], ...] = ()
    ugv_slips: tuple[tuple[float, str], ...] = ()

    # --- derived views -------------------------------------------------------------------
    @property
    def lat_rad(self) -> float:
        return float(np.radians(self.lat_deg))

    @property
    def lon_rad(self) -> float:
        return float(np.radians(self.lon_deg))

    @property
    def frame(self) -> LocalFrame:
        """ENU frame at the origin, ground level."""
        return LocalFrame(self.lat_rad, self.lon_rad, float(self.h_m))

    @property
    def mask(self) -> masks.Mask:
        if self.site.mask == "map":
            u = self.uav
            rx = (u.center_en_m[0], u.center_en_m[1], u.height_agl_m)
            return self.site_map.sky_mask(self.frame, rx, np.radians(self.site.el_min_deg))
        return self.site.mask_at(self.uav.height_agl_m)

    @property
    def site_map(self) -> SiteMap:
        """The map's buildings (:class:`MapSpec`; empty without one)."""
        return _site_map(self.map, self.frame)

    @property
    def buildings(self) -> tuple[Building, ...]:
        own = self.site.buildings(self.uav.height_agl_m) if self.site.mask != "map" else ()
        m = self.site_map
        extra = tuple(
            Building(tuple((float(x), float(y)) for x, y in fp), float(h))
            for fp, h in zip(m.footprints_enu(self.frame), m.heights_m(), strict=True)
        )
        return own + extra

    @property
    def dual_frequency(self) -> bool:
        """Both receivers track the second band too (``frequencies = "L1+L2"``)."""
        return self.frequencies == "L1+L2"

    @property
    def systems(self) -> tuple[str, ...]:
        return nominal_for(self.constellation).systems

    def trajectory(self) -> Trajectory:
        u = self.uav
        c = (u.center_en_m[0], u.center_en_m[1], u.height_agl_m)
        if u.trajectory == "hover":
            az = np.radians(self.site.wall_az_deg or 0.0)
            return Hover(c, u.sway_m, u.sway_period_s, yaw_rad=float(az))
        if u.trajectory == "loiter":
            return Loiter(c, u.loiter_radius_m, u.loiter_period_s, u.height_amp_m)
        hd = np.radians(self.site.street_heading_deg or 0.0)
        return Racetrack(
            c, float(hd), u.racetrack_length_m, u.racetrack_width_m, u.lap_period_s,
            height_amp_m=u.height_amp_m,
        )  # fmt: skip

    def mission(self, t_gps_s: float) -> Mission:
        """The UAV's mission as its autopilot publishes it
        (:func:`sitl_sim.trajectory.mission_of`): its waypoints in ECEF."""
        wps, speed, cyclic = mission_of(self.trajectory())
        return Mission(float(t_gps_s), "uav", self.frame.enu2ecef(wps), speed, cyclic)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)


# --- building from dictionaries ----------------------------------------------------------
_NESTED: dict[str, type] = {
    "site": SiteSpec,
    "uav": UavSpec,
    "imu": ImuSpec,
    "uav_gnss": GnssNoiseSpec,
    "ugv_gnss": GnssNoiseSpec,
    "clock": ClockSpec,
    "uwb": UwbSpec,
    "ugv": UgvSpec,
    "ugv2": UgvSpec,
    "map": MapSpec,
    "expect": ExpectSpec,
}


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """:func:`coopnav_mav.tomlconfig.coerce`, raising :class:`ScenarioError`."""
    try:
        return coerce(value, tp, where)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None


def _build(cls: type, data: dict[str, Any], where: str, base: Any = None) -> Any:
    """:func:`coopnav_mav.tomlconfig.from_dict`, raising :class:`ScenarioError`."""
    try:
        return from_dict(cls, data, where, base)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None


def _nested_spec(key: str, table: Any) -> Any:
    if not isinstance(table, dict):
        raise ScenarioError(f"{key}: expected a table, got {table!r}")
    table = dict(table)
    base = None
    preset = table.pop("preset", None)
    if key == "imu":
        name = preset or table.get("name")
        if name is not None:
            if name not in IMU_PRESETS:
                raise ScenarioError(
                    f"imu: unknown preset {name!r} (choose from {', '.join(IMU_PRESETS)})"
                )
            base = IMU_PRESETS[name]
    elif key in ("uav_gnss", "ugv_gnss") and preset is not None:
        if preset not in GNSS_PRESETS:
            raise ScenarioError(
                f"{key}: unknown preset {preset!r} (choose from {', '.join(GNSS_PRESETS)})"
            )
        base = GNSS_PRESETS[preset]
    elif preset is not None:
        raise ScenarioError(f"{key}: no presets (got preset = {preset!r})")
    return _build(_NESTED[key], table, key, base)


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Build (and validate) a :class:`Scenario` from a TOML/JSON-shaped dict; no resolution."""
    data = dict(data)
    ugv = data.get("ugv")
    if isinstance(ugv, dict) and "failsafe_timeout_s" in ugv:
        raise ScenarioError(
            "ugv.failsafe_timeout_s was removed: a GUIDED target now stays until reached, and "
            "the failsafe is a lost GCS heartbeat (ugv.fs_gcs_enable, ugv.fs_gcs_timeout_s, "
            "ugv.fs_timeout_s)"
        )
    for key in ("ugv", "ugv2"):
        spec = data.get(key)
        if isinstance(spec, dict) and _is_one_polygon(spec.get("geofence_enu_m")):
            data[key] = {**spec, "geofence_enu_m": [spec["geofence_enu_m"]]}
    optional = ("ugv2",)  # None: no second UGV (as to_dict writes it)
    nested = {
        k: None if (k in optional and data[k] is None) else _nested_spec(k, data[k])
        for k in list(data)
        if k in _NESTED
    }
    for k in nested:
        data.pop(k)
    for key in ("slips", "ugv_slips"):
        if key in data:
            data[key] = _coerce_slips(data[key], key)
    sc = _build(Scenario, {k: v for k, v in data.items() if k not in ("slips", "ugv_slips")}, "")
    sc = replace(sc, **nested, **{k: data[k] for k in ("slips", "ugv_slips") if k in data})
    for key in ("ugv", "ugv2"):
        spec = getattr(sc, key)
        if spec is not None and spec.geofence_enu_m is not None:
            sc = replace(
                sc, **{key: replace(spec, geofence_enu_m=_normalise_polys(spec.geofence_enu_m))}
            )
    _validate(sc)
    return sc


def _coerce_slips(value: Any, where: str) -> tuple[tuple[float, str], ...]:
    if not isinstance(value, list | tuple):
        raise ScenarioError(f"{where}: expected a list of [t_rel_s, sat_id]")
    out = []
    for i, item in enumerate(value):
        if not isinstance(item, list | tuple) or len(item) != 2:
            raise ScenarioError(f"{where}[{i}]: expected [t_rel_s, sat_id], got {item!r}")
        out.append(
            (_coerce(item[0], float, f"{where}[{i}]"), _coerce(item[1], str, f"{where}[{i}]"))
        )
    return tuple(out)


def _is_one_polygon(value: Any) -> bool:
    """True for ``[[x, y], ...]`` (one polygon) as opposed to ``[[[x, y], ...], ...]``."""
    return (
        isinstance(value, list | tuple)
        and len(value) > 0
        and isinstance(value[0], list | tuple)
        and len(value[0]) > 0
        and not isinstance(value[0][0], list | tuple)
    )


def _normalise_polys(value: Any) -> tuple[tuple[tuple[float, float], ...], ...]:
    """Check a tuple of polygons (each at least a triangle)."""
    polys = []
    for i, poly in enumerate(value):
        pts = tuple((float(p[0]), float(p[1])) for p in poly)
        if len(pts) < 3:
            raise ScenarioError(f"ugv.geofence_enu_m[{i}]: a polygon needs 3 or more vertices")
        polys.append(pts)
    return tuple(polys)


def _validate(sc: Scenario) -> None:
    def bad(msg: str) -> None:
        raise ScenarioError(msg)

    try:
        nominal_for(sc.constellation)
    except ValueError as exc:
        bad(f"constellation: {exc}")
    if sc.frequencies not in FREQUENCIES:
        bad(f"frequencies: unknown {sc.frequencies!r} (choose from {', '.join(FREQUENCIES)})")
    if sc.site.mask not in (*masks.PRESETS, "map"):
        bad(f"site.mask: unknown mask {sc.site.mask!r} (choose from "
            f"{', '.join(masks.PRESETS)} or map)")  # fmt: skip
    mp = sc.map
    if len(mp.footprints_enu_m) != len(mp.heights_m):
        bad("map: footprints_enu_m and heights_m must have one entry each per building")
    if any(len(fp) < 3 for fp in mp.footprints_enu_m) or any(not h > 0 for h in mp.heights_m):
        bad("map: a footprint needs 3 or more vertices and a height > 0")
    if sc.site.mask == "map" and mp.file is None and not mp.footprints_enu_m:
        bad('site.mask = "map" needs a [map] (file or footprints_enu_m)')
    if sc.uav.trajectory not in ("hover", "loiter", "racetrack"):
        bad(f"uav.trajectory: unknown {sc.uav.trajectory!r} (hover, loiter or racetrack)")
    if not sc.duration_s > 0:
        bad(f"duration_s: must be > 0, got {sc.duration_s}")
    if not (0 < sc.gnss_hz <= MAX_GNSS_HZ):
        bad(f"gnss_hz: must be in (0, {MAX_GNSS_HZ:g}], got {sc.gnss_hz}")
    if not sc.imu_hz > 0:
        bad(f"imu_hz: must be > 0, got {sc.imu_hz}")
    ratio = sc.imu_hz / sc.gnss_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        bad(f"imu_hz/gnss_hz must be a whole number, got {sc.imu_hz}/{sc.gnss_hz}")
    if sc.uwb_hz < 0 or sc.uwb_hz > sc.gnss_hz:
        bad(f"uwb_hz: must be in [0, gnss_hz], got {sc.uwb_hz}")
    if sc.uwb_hz > 0:
        r = sc.gnss_hz / sc.uwb_hz
        if abs(r - round(r)) > 1e-9:
            bad(f"gnss_hz/uwb_hz must be a whole number, got {sc.gnss_hz}/{sc.uwb_hz}")
    if sc.lat_deg is not None and not -90 <= sc.lat_deg <= 90:
        bad(f"lat_deg: must be in [-90, 90], got {sc.lat_deg}")
    if sc.rel_humidity is not None and not 0 <= sc.rel_humidity <= 1:
        bad(f"rel_humidity: must be in [0, 1], got {sc.rel_humidity}")
    low = sc.uav.height_agl_m - sc.uav.height_amp_m - sc.uav.sway_m
    if low < 2.0:
        bad(f"uav: the flight comes within {low:.1f} m of the ground (keep >= 2 m)")
    for key in ("ugv", "ugv2"):
        u = getattr(sc, key)
        if u is None:
            continue
        if u.max_step_m < 0 or u.arrive_tol_m <= 0 or u.nav_tau_s < 0:
            bad(f"{key}: max_step_m and nav_tau_s must be >= 0 and arrive_tol_m > 0")
        if u.fs_gcs_timeout_s <= 0 or u.fs_timeout_s < 0:
            bad(f"{key}: fs_gcs_timeout_s must be > 0 and fs_timeout_s >= 0")
        if u.initial_mode not in UGV_MODES:
            bad(f"{key}.initial_mode: {u.initial_mode!r} is not one of {', '.join(UGV_MODES)}")
    if sc.uav.ahrs_tilt_sigma_deg < 0 or sc.uav.ahrs_heading_sigma_deg < 0:
        bad("uav: ahrs_tilt_sigma_deg and ahrs_heading_sigma_deg must be >= 0")
    _validate_expect(sc.expect, bad)


def _validate_expect(ex: ExpectSpec, bad) -> None:
    for name in ("gnss_only_rms_3d_m", "pdop_rms"):
        band = getattr(ex, name)
        if band is not None and not 0 < band[0] < band[1]:
            bad(f"expect.{name}: expected [lo, hi] with 0 < lo < hi, got {list(band)}")
    if ex.pdop_rms is not None and ex.pdop_rms[0] < 1.0:
        bad(f"expect.pdop_rms: a PDOP is at least 1, got {list(ex.pdop_rms)}")
    if ex.runs < 1 or not ex.duration_s > 0 or not ex.max_pdop >= 1.0:
        bad("expect: runs must be >= 1, duration_s > 0 and max_pdop >= 1")


# --- resolution from the seed ------------------------------------------------------------
def resolve(sc: Scenario, seed: int) -> Scenario:
    """Fill every open field from the ``scenario`` stream of ``seed``.  All draws are made
    in a fixed order whether or not the field is open, so fixing one field never changes
    the others."""
    rng = stream(seed, "scenario")
    ot = draw_origin_time(rng)
    wall_az = float(rng.uniform(0.0, 360.0))
    street = float(rng.uniform(0.0, 180.0))
    humidity = float(rng.uniform(0.2, 0.9))
    ugv_dist = float(rng.uniform(*sc.ugv.start_dist_m))
    ugv_u = float(rng.uniform(-1.0, 1.0))
    ugv_side = 1.0 if rng.uniform() < 0.5 else -1.0
    t_in_nav = float(rng.uniform())  # where in a navigation file's coverage to start
    ugv2_draw = (float(rng.uniform()), float(rng.uniform(-1.0, 1.0)),
                 1.0 if rng.uniform() < 0.5 else -1.0)  # fmt: skip
    site = sc.site
    site = replace(
        site,
        wall_az_deg=wall_az if site.wall_az_deg is None else site.wall_az_deg,
        street_heading_deg=street if site.street_heading_deg is None else site.street_heading_deg,
    )
    t_start = sc.t_start_gps_s
    if t_start is None:
        if sc.nav_file is not None:
            t0, t1 = nav_coverage(sc.nav_file, sc.systems)
            hi = t1 - sc.duration_s - 1.0
            if hi < t0:
                raise ScenarioError(f"nav_file {sc.nav_file}: covers less than duration_s")
            t_start = t0 + t_in_nav * (hi - t0)
        else:
            t_start = ot.t_gps_s
        t_start = float(np.floor(t_start))
    ugv = _ugv_start(sc.ugv, sc, site, ugv_dist, ugv_u, ugv_side)
    ugv2 = sc.ugv2
    if ugv2 is not None:
        f, u2, side2 = ugv2_draw
        lo, hi = ugv2.start_dist_m
        ugv2 = _ugv_start(ugv2, sc, site, lo + f * (hi - lo), u2, side2)
    lat, lon = float(np.degrees(ot.lat_rad)), float(np.degrees(ot.lon_rad))
    if sc.map.file is not None:  # a map is a place
        lon, lat = load_map_file(sc.map.file).centroid_lonlat_deg()
    elif sc.nav_file is not None and sc.lat_deg is None and sc.lon_deg is None:
        lat, lon = nav_origin(sc, t_start, lat, lon, stream(seed, "nav_origin"))
    return replace(
        sc,
        seed=int(seed),
        lat_deg=lat if sc.lat_deg is None else sc.lat_deg,
        lon_deg=lon if sc.lon_deg is None else sc.lon_deg,
        h_m=ot.h_m if sc.h_m is None else sc.h_m,
        t_start_gps_s=t_start,
        rel_humidity=humidity if sc.rel_humidity is None else sc.rel_humidity,
        site=site,
        ugv=ugv,
        ugv2=ugv2,
    )


def _ugv_start(ugv: UgvSpec, sc: Scenario, site: SiteSpec, dist: float, u: float, side: float):
    """The UGV with its start drawn (when open): ``dist`` from the UAV, on the street for
    the canyon or a map (``side`` the end, ``u`` across), on the open side for the
    building."""
    if ugv.start_enu_m is not None:
        return ugv
    ce = np.asarray(sc.uav.center_en_m, float)
    if site.mask in ("urban-canyon", "map"):  # a map's street: street_heading_deg
        hd = np.radians(site.street_heading_deg)
        axis = np.array([np.sin(hd), np.cos(hd)])
        right = np.array([np.cos(hd), -np.sin(hd)])
        half_w = 0.4 * min(site.dist_right_m, site.dist_left_m)
        st = ce + side * dist * axis + u * half_w * right
    else:
        if site.mask == "building":  # on the open side, away from the wall
            bearing = np.radians(site.wall_az_deg + 180.0 + 80.0 * u)
        else:
            bearing = np.pi * u
        st = ce + dist * np.array([np.sin(bearing), np.cos(bearing)])
    return replace(ugv, start_enu_m=(float(st[0]), float(st[1])))


NAV_DENSE_SHARE = 0.8
"""A flight under a navigation file starts where at least this share of the file's most
satellites at once have an ephemeris (a station's file has stray records hours out)."""


def nav_coverage(nav_file: str, systems: tuple[str, ...] | None = None) -> tuple[float, float]:
    """GPS-time span of a RINEX navigation file (via ``coopnav_mav.gnss_files``) over which
    the satellites of ``systems`` (None: all) are there: the longest stretch, sampled every
    ten minutes, with at least :data:`NAV_DENSE_SHARE` of the most seen at once."""
    src = load_orbit_file(nav_file)
    t0, t1 = src.coverage()
    t = np.arange(t0, t1 + 1.0, 600.0)
    ids = np.array(src.sat_ids)
    sel = (
        np.ones(len(ids), dtype=bool)
        if systems is None
        else np.isin(np.array([s[0] for s in ids]), systems)
    )
    n = np.array([int(np.sum(src.states(float(x)).valid & sel)) for x in t])  # a day: 150
    if n.max() == 0:
        return t0, t1
    ok = n >= NAV_DENSE_SHARE * n.max()
    best, start, run = (0, 0), None, 0
    for i, v in enumerate(ok):
        if v and start is None:
            start = i
        if not v and start is not None:
            start = None
        if start is not None and i - start + 1 > run:
            run, best = i - start + 1, (start, i)
    return float(t[best[0]]), float(t[best[1]])


NAV_ORIGIN_GRID_DEG = 2.0
"""Spacing of the places :func:`nav_origin` compares (degrees of latitude and longitude)."""
NAV_ORIGIN_SHARE = 0.8
"""Under a station's navigation file, a place to fly is one whose sky holds at least this
share of the satellites the best place sees (ELKO's mixed file: 17-26 near the station,
5-10 on the far side of the Earth; at half the best, a place in Africa with 10 above the
mask left the UAV beside the wall 3 and no solution in 30 min)."""


def nav_sky_counts(sc: Scenario, t_gps_s: float, lat_deg, lon_deg) -> np.ndarray:
    """Satellites of ``sc.systems`` with an ephemeris in ``sc.nav_file`` above the site's
    ``el_min_deg`` at each place ``(lat_deg, lon_deg)`` (arrays of one shape, height 0),
    the fewest over the flight (its start, middle and end)."""
    from coopnav_mav.core.frames import lla2ecef

    src = load_orbit_file(sc.nav_file)
    p = lla2ecef(np.radians(lat_deg), np.radians(lon_deg), 0.0).reshape(-1, 3)
    up = p / np.linalg.norm(p, axis=1, keepdims=True)
    sin_mask = np.sin(np.radians(sc.site.el_min_deg))
    fewest = None
    for t in t_gps_s + np.array([0.0, 0.5, 1.0]) * sc.duration_s:
        st = src.states(float(t))
        ok = st.valid & np.isin(np.array([s[0] for s in st.sat_ids]), sc.systems)
        d = st.pos_ecef_m[ok][None, :, :] - p[:, None, :]  # (places, satellites, 3)
        sin_el = np.einsum("psk,pk->ps", d, up) / np.linalg.norm(d, axis=2)
        n = (sin_el > sin_mask).sum(axis=1)
        fewest = n if fewest is None else np.minimum(fewest, n)
    return fewest.reshape(np.shape(lat_deg))


def nav_origin(sc: Scenario, t_gps_s: float, lat_deg: float, lon_deg: float, rng) -> tuple:
    """Where a flight under a navigation file takes place.

    A global broadcast file (an ephemeris at the start for at least
    :data:`NAV_DENSE_SHARE` of its satellites) is a sky everywhere: the drawn origin.  A
    station's file holds only the ephemerides its station received, so far from it the sky
    is nearly empty: the drawn origin when its sky holds at least :data:`NAV_ORIGIN_SHARE`
    of the satellites the best place on Earth sees (:func:`nav_sky_counts` on a
    :data:`NAV_ORIGIN_GRID_DEG` grid), else a place drawn by ``rng`` (area-weighted, within
    a grid cell) among those that do."""
    st = load_orbit_file(sc.nav_file).states(float(t_gps_s))
    mine = np.isin(np.array([s[0] for s in st.sat_ids]), sc.systems)
    if (st.valid & mine).sum() >= NAV_DENSE_SHARE * mine.sum():
        return lat_deg, lon_deg
    step = NAV_ORIGIN_GRID_DEG
    lat_max = np.degrees(LAT_MAX_RAD)
    lats = np.arange(-lat_max + step / 2, lat_max, step)
    lons = np.arange(-180.0 + step / 2, 180.0, step)
    glat, glon = (g.ravel() for g in np.meshgrid(lats, lons, indexing="ij"))
    n = nav_sky_counts(sc, t_gps_s, np.append(glat, lat_deg), np.append(glon, lon_deg))
    need = NAV_ORIGIN_SHARE * n[:-1].max()
    if n[-1] >= need:
        return lat_deg, lon_deg
    ok = np.flatnonzero(n[:-1] >= need)
    w = np.cos(np.radians(glat[ok]))
    k = ok[rng.choice(len(ok), p=w / w.sum())]
    jitter = rng.uniform(-step / 2, step / 2, size=2)
    return float(glat[k] + jitter[0]), float(glon[k] + jitter[1])


@functools.lru_cache(maxsize=4)
def load_orbit_file(nav_file: str):
    """The broadcast-ephemeris orbit source of a RINEX navigation file (cached: resolving a
    scenario and building its world read the same file)."""
    try:
        from coopnav_mav.gnss_files import load_nav
    except ImportError as exc:  # the loader lands with the orbits package
        raise ScenarioError(f"nav_file {nav_file}: no RINEX loader available ({exc})") from exc
    try:
        return load_nav(nav_file)
    except (OSError, ValueError) as exc:
        raise ScenarioError(f"nav_file {nav_file}: {exc}") from exc


@functools.lru_cache(maxsize=8)
def load_map_file(path: str) -> SiteMap:
    """A map file's buildings (:func:`coopnav_mav.mapfile.load_map`; cached)."""
    from coopnav_mav.mapfile import MapError, load_map

    try:
        return load_map(path)
    except MapError as exc:
        raise ScenarioError(str(exc)) from None


@functools.lru_cache(maxsize=32)
def _map_in(spec: MapSpec, lat_deg: float, lon_deg: float, h_m: float) -> SiteMap:
    frame = LocalFrame(np.radians(lat_deg), np.radians(lon_deg), h_m)
    own = SiteMap.from_enu(frame, spec.footprints_enu_m, spec.heights_m)
    if spec.file is None:
        return own
    m = load_map_file(spec.file)
    if np.any(~np.isfinite(m.heights_m())):
        raise ScenarioError(f"map {spec.file}: a building without a height (the simulator "
                            "needs each one's: a height or building:levels property)")  # fmt: skip
    return SiteMap(m.buildings + own.buildings)


def _site_map(spec: MapSpec, frame: LocalFrame) -> SiteMap:
    if spec.file is None and not spec.footprints_enu_m:
        return SiteMap()
    return _map_in(spec, float(np.degrees(frame.lat0_rad)), float(np.degrees(frame.lon0_rad)),
                   float(frame.h0_m))  # fmt: skip


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.replace("__", ".").split(".")
    d = data
    for p in parts[:-1]:
        nxt = d.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise ScenarioError(f"override {key}: {p} is not a table")
        d = nxt
    if isinstance(value, tuple):
        value = list(value)
    d[parts[-1]] = value


def scenario_path(name_or_path: str) -> Path:
    if name_or_path in NAMED:
        return SCENARIO_DIR / f"{name_or_path}.toml"
    p = Path(name_or_path)
    if p.suffix == ".toml":
        if not p.is_file():
            raise ScenarioError(f"scenario file not found: {name_or_path}")
        return p
    raise ScenarioError(
        f"unknown scenario {name_or_path!r} (choose from {', '.join(NAMED)} or give a .toml path)"
    )


def load_scenario(name_or_path: str = "urban-canyon", seed: int = 0, **overrides: Any) -> Scenario:
    """Read a preset or TOML file, apply ``overrides`` and resolve it with ``seed``.

    Raises :class:`ScenarioError` (a ``ValueError``) with a one-line message for an unknown
    name, unreadable or malformed TOML, unknown keys or bad values."""
    path = scenario_path(name_or_path)
    try:
        data = read_toml(path)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    for k, v in overrides.items():
        _set_dotted(data, k, v)
    files = data.pop("nav_files", None)
    if files is not None:
        con = str(data.get("constellation", "gps"))
        if not isinstance(files, dict) or con not in files:
            raise ScenarioError(f"nav_files: no navigation file for constellation {con!r}")
        data.setdefault("nav_file", files[con])
    mp = data.get("map")
    if (
        isinstance(mp, dict)
        and isinstance(mp.get("file"), str)
        and not Path(mp["file"]).is_absolute()
    ):
        data["map"] = {**mp, "file": str((path.parent / mp["file"]).resolve())}
    if data.get("nav_file") and not Path(data["nav_file"]).is_absolute():
        cand = (path.parent / data["nav_file"]).resolve()
        if cand.exists():
            data["nav_file"] = str(cand)
        elif path.parent == SCENARIO_DIR:
            raise ScenarioError(
                f"{path.stem}: its navigation file {data['nav_file']} is not here (it is read "
                "from the repository's tests/data: run from a source checkout)"
            )
    sc = scenario_from_dict(data)
    return resolve(sc, seed)
