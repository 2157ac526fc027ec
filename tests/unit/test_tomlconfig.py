"""The one TOML -> frozen-dataclass loader: the companion's --config file and the
simulator's scenarios go through it; unknown keys and bad values are one-line errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopnav_mav.app.config import companion_config
from coopnav_mav.core.companion import CompanionConfig
from coopnav_mav.core.sensor_specs import GNSS_PRESETS, IMU_PRESETS, OPEN_SKY_GNSS
from coopnav_mav.tomlconfig import ConfigError, from_dict, load
from sitl_sim.scenario import GNSS_PRESETS as SCENARIO_GNSS_PRESETS
from sitl_sim.scenario import ScenarioError, load_scenario

FULL = """
keepout_sigma_k = 2
origin_lla = [39.6, -79.9, 300]
[nav]
motion = "ins"
gate_uwb_chi2 = 9.0
use_carrier = false
[nav.imu]
preset = "tactical"
accel_vrw_mps_rthz = 6e-4
[nav.gnss]
preset = "open-sky"
[nav.uwb]
filter_sigma_m = 0.08
[planner]
strategy = "regional"
keepout_radius_m = 50
n_headings = 12
geofence_enu_m = [[-200, -200], [200, -200], [200, 200], [-200, 200]]
"""


def test_every_table_lands_in_its_frozen_dataclass(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(FULL)
    cfg = companion_config(p)
    assert isinstance(cfg, CompanionConfig)
    assert cfg.keepout_sigma_k == 2.0 and isinstance(cfg.keepout_sigma_k, float)
    assert cfg.origin_lla == (39.6, -79.9, 300.0)
    assert cfg.nav.gate_uwb_chi2 == 9.0 and cfg.nav.use_carrier is False
    # a preset is the base; the table's keys replace its fields
    tactical = IMU_PRESETS["tactical"]
    assert cfg.nav.imu.gyro_arw_rps_rthz == tactical.gyro_arw_rps_rthz
    assert cfg.nav.imu.accel_vrw_mps_rthz == 6e-4 != tactical.accel_vrw_mps_rthz
    assert cfg.nav.gnss == OPEN_SKY_GNSS
    assert cfg.nav.uwb.filter_sigma_m == 0.08
    # untouched fields keep the app's defaults
    assert cfg.nav.clock == CompanionConfig().nav.clock
    assert cfg.planner.strategy == "regional" and cfg.planner.n_headings == 12
    np.testing.assert_array_equal(
        cfg.planner.geofence_enu_m, [[-200, -200], [200, -200], [200, 200], [-200, 200]]
    )
    with pytest.raises(AttributeError):
        cfg.planner.strategy = "greedy"  # frozen


def test_defaults_and_strategy_override():
    cfg = companion_config()
    assert cfg.planner.strategy == "feasible" and cfg.ugv_role == "planned"
    default = CompanionConfig()  # one default, the dataclasses'
    assert (cfg.planner.strategy, cfg.planner.objective) == (
        default.planner.strategy, default.planner.objective
    )  # fmt: skip
    cfg = companion_config(strategy="greedy", table={"planner": {"strategy": "regional"}})
    assert cfg.planner.strategy == "greedy"  # the command line wins over the file
    cfg = companion_config(table={"ugv_role": "absent"}, ugv_role="parked")
    assert cfg.ugv_role == "parked" and cfg.strategy == "none"


def test_the_app_runs_the_differential_filter_unless_told_not_to():
    assert companion_config().nav.differential == "auto"  # the app's default
    assert CompanionConfig().nav.differential == "off"  # the library's
    on = {"nav": {"differential": "auto"}}
    assert companion_config(table=on).nav.differential == "auto"  # the file's
    off = {"nav": {"differential": "off"}}
    assert companion_config(table=off).nav.differential == "off"  # the file's
    assert companion_config(table=off, differential="auto").nav.differential == "auto"
    with pytest.raises(ConfigError, match="differential"):
        companion_config(differential="on")
    with pytest.raises(ConfigError, match="differential"):
        companion_config(table={"nav": {"differential": "yes"}})


@pytest.mark.parametrize(
    "bad", [{"ugv_role": "none"}, {"plan": True}, {"planner": {"strategy": "none"}}]
)
def test_the_old_words_are_refused(bad):
    with pytest.raises(ConfigError):
        companion_config(table=bad)


@pytest.mark.parametrize(
    "text, match",
    [
        ("bogus = 1", "unknown key"),
        ("[nav]\nspeed = 3", r"unknown key\(s\) speed in \[nav\]"),
        ("[nav.imu]\npreset = 'navigation'", "nav.imu: unknown preset"),
        ("[nav]\nmotion = 'teleport'", "motion"),
        ("[nav]\ngate_uwb_chi2 = 'wide'", "nav.gate_uwb_chi2: expected a number"),
        ("[nav]\nuse_uwb = 1", "nav.use_uwb: expected true/false"),
        ("[nav]\nmin_sats_init = 2", "min_sats_init"),
        ("[planner]\nstrategy = 'best'", "unknown strategy"),
        ("[planner]\nn_headings = 2.5", "n_headings: expected an integer"),
        ("[planner]\ngeofence_enu_m = [[0, 0], [1]]", "geofence_enu_m"),
        ("origin_lla = [1, 2]", "origin_lla: expected 3 items"),
        ("keepout_sigma_k = -1", "keepout_sigma_k"),
        ("keepout_sigma_k = nan", "finite"),
        ("nav = 3", "nav: expected a table"),
        ("[nav\n", "bad TOML"),
    ],
)
def test_a_bad_file_is_one_line_naming_the_key(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as exc:
        companion_config(p)
    assert "\n" not in str(exc.value) and str(p) in str(exc.value)


def test_missing_file():
    with pytest.raises(ConfigError, match="not found"):
        load(CompanionConfig, "/nonexistent/c.toml")


def test_from_dict_validates_through_the_dataclass():
    with pytest.raises(ConfigError, match="planner"):
        from_dict(CompanionConfig, {"planner": {"grid_step_m": 100.0, "grid_size_m": 10.0}})
    cfg = from_dict(CompanionConfig, {"ugv_role": "parked"})
    assert cfg.ugv_role == "parked" and math.isfinite(cfg.keepout_sigma_k)
    with pytest.raises(ConfigError, match="ugv_role"):
        from_dict(CompanionConfig, {"ugv_role": "none"})


def test_the_simulator_shares_the_loader_and_the_presets(tmp_path):
    assert SCENARIO_GNSS_PRESETS is GNSS_PRESETS
    p = tmp_path / "s.toml"
    p.write_text("[uav]\nspeed = 3")
    with pytest.raises(ScenarioError, match=r"unknown key\(s\) speed in \[uav\]"):
        load_scenario(str(p))
    p.write_text("[uav_gnss]\npreset = 'open-sky'\n[imu]\npreset = 'tactical'")
    sc = load_scenario(str(p))
    assert sc.uav_gnss == OPEN_SKY_GNSS and sc.imu == IMU_PRESETS["tactical"]


def test_a_strategy_set_over_the_defaults_takes_its_own_objective(tmp_path):
    """The app's default (feasible) derives the ``filter`` objective; a strategy given on
    the command line or in a file without an objective takes its own (the paper's pdop for
    greedy and regional), as the experiments fly it; a named objective is kept."""
    from coopnav_mav.core.planner.config import PlannerConfig

    assert companion_config().planner.objective == "filter"
    for strategy in ("greedy", "regional"):
        assert (
            companion_config(strategy=strategy).planner.objective
            == PlannerConfig(strategy=strategy).objective
            == "pdop"
        )
    p = tmp_path / "c.toml"
    p.write_text('[planner]\nstrategy = "regional"\n')
    assert companion_config(p).planner.objective == "pdop"
    p.write_text('[planner]\nstrategy = "regional"\nobjective = "covariance"\n')
    assert companion_config(p, "greedy").planner.objective == "covariance"
    assert companion_config(p, "feasible").planner.objective == "covariance"


@pytest.mark.parametrize(
    "gnss", [{"mp_el_model": "bogus"}, {"mp_tau_s": -1.0}, {"code_sigma_m": -0.5}]
)
def test_a_bad_receiver_spec_is_refused_by_the_spec_itself(gnss):
    """The companion's file is checked as the scenario is (the spec owns its checks), not
    accepted and then failing at every epoch."""
    with pytest.raises(ConfigError, match="nav.gnss"):
        companion_config(table={"nav": {"gnss": gnss}})
