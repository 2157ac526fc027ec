"""The companion's configuration: a TOML file into the frozen dataclasses, and the one
function that builds the companion (``coopnav run``, ``coopnav demo`` and the replay).

File layout (every key optional; unknown keys and bad values are one-line errors)::

    keepout_sigma_k = 3.0            # CompanionConfig's own keys at the top
    plan = true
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

The defaults are the paper's (the dataclasses'), with the ``feasible`` strategy: the
planner the app is for.  ``--strategy`` on the command line replaces the file's.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from coopnav_mav.core.companion import Companion, CompanionConfig
from coopnav_mav.core.enums import STRATEGIES
from coopnav_mav.core.planner.config import PlannerConfig
from coopnav_mav.core.sensor_specs import GNSS_PRESETS, IMU_PRESETS, GnssNoiseSpec, ImuSpec
from coopnav_mav.tomlconfig import ConfigError, from_dict, read_toml

DEFAULT_STRATEGY = "feasible"
APP_DEFAULTS = CompanionConfig(planner=PlannerConfig(strategy=DEFAULT_STRATEGY))
"""The companion's configuration when no file says otherwise."""

PRESETS = {ImuSpec: IMU_PRESETS, GnssNoiseSpec: GNSS_PRESETS}


def companion_config(
    path: str | Path | None = None, strategy: str | None = None, table: dict | None = None
) -> CompanionConfig:
    """:data:`APP_DEFAULTS` with the TOML file at ``path`` (or an already parsed ``table``)
    applied, then ``strategy`` (None: the file's).  :class:`ConfigError` on a bad file.

    The planner's objective is its strategy's default (``PlannerConfig.objective`` None)
    unless a file or table names one: a merged config would otherwise keep the objective
    its base strategy derived (``feasible``'s ``filter`` under ``--strategy greedy``)."""
    cfg = APP_DEFAULTS
    named = False
    if path is not None:
        data = read_toml(path)
        named = "objective" in data.get("planner", {})
        try:
            cfg = from_dict(CompanionConfig, data, "", cfg, PRESETS)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    if table is not None:
        named = named or "objective" in table.get("planner", {})
        cfg = from_dict(CompanionConfig, table, "", cfg, PRESETS)
    if strategy is not None:
        if strategy not in STRATEGIES:
            raise ConfigError(
                f"unknown strategy {strategy!r} (choose from {', '.join(STRATEGIES)})"
            )
        cfg = replace(cfg, planner=replace(cfg.planner, strategy=strategy))
    if not named:
        cfg = replace(cfg, planner=replace(cfg.planner, objective=None))
    return cfg


def build_companion(config: CompanionConfig | None = None) -> Companion:
    """The companion every driver runs: live (``coopnav run``), the demo and the replay."""
    return Companion(config if config is not None else APP_DEFAULTS)
