"""The companion's configuration: a TOML file into the frozen dataclasses (``coopnav run``,
``coopnav demo`` and the replay build their companion from it).

File layout (every key optional; unknown keys and bad values are one-line errors)::

    keepout_sigma_k = 3.0            # CompanionConfig's own keys at the top
    ugv_role = "planned"             # "absent" | "parked" | "planned"
    origin_lla = [39.6, -79.9, 300.0]
    [nav]                            # NavConfig (coopnav_mav/core/nav/config.py)
    motion = "ins"
    gate_uwb_chi2 = 10.83
    [nav.imu]                        # ImuSpec: a preset, then any field
    preset = "tactical"
    [nav.gnss]                       # GnssNoiseSpec: preset "challenged" | "open-sky"
    [nav.uwb]                        # UwbSpec
    [planner]                        # PlannerConfig (coopnav_mav/core/planner/config.py)
    strategy = "feasible"
    keepout_radius_m = 70.0
    geofence_enu_m = [[-200, -200], [200, -200], [200, 200], [-200, 200]]

The defaults are the paper's (the dataclasses'), with the ``feasible`` strategy (the
planner the app is for), a planned UGV and the differential filter on (``nav.differential
= "auto"``: double differences with the UGV's raw GNSS whenever it arrives, the UAV's
receiver alone when it does not; ``"off"``: the UAV's receiver alone always, the library's
``NavConfig`` default).
``--strategy``, ``--ugv-role`` and ``--differential`` on the command line replace the
file's.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from coopnav_mav.core.companion import CompanionConfig
from coopnav_mav.core.enums import DIFFERENTIAL_MODES, PLANNER_STRATEGIES, UGV_ROLES
from coopnav_mav.core.sensor_specs import GNSS_PRESETS, IMU_PRESETS, GnssNoiseSpec, ImuSpec
from coopnav_mav.tomlconfig import ConfigError, from_dict, read_toml

PRESETS = {ImuSpec: IMU_PRESETS, GnssNoiseSpec: GNSS_PRESETS}


def _names(data: dict, table: str, key: str) -> bool:
    """The file's ``[table]`` names ``key`` (a table that is not one: the loader's error)."""
    t = data.get(table, {})
    return isinstance(t, dict) and key in t


def companion_config(
    path: str | Path | None = None,
    strategy: str | None = None,
    table: dict | None = None,
    ugv_role: str | None = None,
    differential: str | None = None,
) -> CompanionConfig:
    """The defaults with the TOML file at ``path`` (or an already parsed ``table``) applied,
    then ``strategy``, ``ugv_role`` and ``differential`` (None: the file's, else ``auto``).
    :class:`ConfigError` on a bad file or value.

    The planner's objective is its strategy's default (``PlannerConfig.objective`` None)
    unless a file or table names one: a merged config would otherwise keep the objective
    its base strategy derived (``feasible``'s ``filter`` under ``--strategy greedy``)."""
    cfg = CompanionConfig()
    named = False
    diff_named = False
    if path is not None:
        data = read_toml(path)
        named = _names(data, "planner", "objective")
        diff_named = _names(data, "nav", "differential")
        try:
            cfg = from_dict(CompanionConfig, data, "", cfg, PRESETS)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    if table is not None:
        named = named or _names(table, "planner", "objective")
        diff_named = diff_named or _names(table, "nav", "differential")
        cfg = from_dict(CompanionConfig, table, "", cfg, PRESETS)
    if strategy is not None:
        if strategy not in PLANNER_STRATEGIES:
            raise ConfigError(
                f"unknown strategy {strategy!r} (choose from {', '.join(PLANNER_STRATEGIES)})"
            )
        cfg = replace(cfg, planner=replace(cfg.planner, strategy=strategy))
    if ugv_role is not None:
        if ugv_role not in UGV_ROLES:
            raise ConfigError(f"unknown UGV role {ugv_role!r} (choose from {', '.join(UGV_ROLES)})")
        cfg = replace(cfg, ugv_role=ugv_role)
    if differential is not None or not diff_named:
        mode = "auto" if differential is None else differential
        if mode not in DIFFERENTIAL_MODES:
            raise ConfigError(
                f"unknown differential mode {mode!r} (choose from {', '.join(DIFFERENTIAL_MODES)})"
            )
        cfg = replace(cfg, nav=replace(cfg.nav, differential=mode))
    if not named:
        cfg = replace(cfg, planner=replace(cfg.planner, objective=None))
    return cfg
