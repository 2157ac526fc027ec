"""Scenarios: presets with the paper's defaults, seeded resolution, overrides, bad input."""

import dataclasses

import numpy as np
import pytest

from sitl_sim.scenario import (
    PRESETS,
    ExpectSpec,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_from_dict,
)


def test_presets_and_paper_defaults():
    assert PRESETS[0] == "urban-canyon" and load_scenario().name == "urban-canyon"
    for name in PRESETS:
        sc = load_scenario(name, seed=1)
        assert sc.name == name and sc.site.mask == name
        assert sc.imu_hz == 100 and sc.gnss_hz == 1 and sc.uwb_hz == 1 and sc.duration_s == 600
        assert (
            sc.ugv.max_step_m == 1.0
            and sc.uwb.nlos_bias_m == 0.061
            and sc.uwb.nlos_sigma_m == 0.028
        )
        assert sc.ugv_gnss.mp_sigma_m < 1.0  # the UGV is not GNSS-challenged
    b = load_scenario("building")
    assert (
        b.site.block_width_deg == 180 and b.site.block_el_deg == 50 and b.uav.trajectory == "hover"
    )
    assert b.uav_gnss.mp_sigma_m == 8.0 and b.uav_gnss.mp_tau_s == 120.0
    assert load_scenario("urban-canyon").uav.trajectory == "racetrack"
    assert load_scenario("open-sky").uav_gnss.mp_sigma_m == 0.3
    assert Scenario().uav_gnss.mp_sigma_m == 8.0  # dataclass defaults are the paper's too


def test_resolution_from_the_seed():
    a, b, c = (load_scenario("building", seed=s) for s in (5, 5, 6))
    assert a == b and a != c
    for sc in (a, c):
        assert -60 <= sc.lat_deg <= 60 and 0 <= sc.h_m <= 500
        assert sc.t_start_gps_s == np.floor(sc.t_start_gps_s)
        assert 0 <= sc.site.wall_az_deg < 360 and sc.rel_humidity is not None
        assert sc.ugv.start_enu_m is not None
    # fixing one field does not change the others
    d = load_scenario("building", seed=5, lat_deg=10.0)
    assert d.lat_deg == 10.0 and d.lon_deg == a.lon_deg and d.t_start_gps_s == a.t_start_gps_s
    assert d.site.wall_az_deg == a.site.wall_az_deg
    # the drawn UGV start lies on the open side of the building, 75-120 m away
    az = np.radians(a.site.wall_az_deg)
    s = np.array(a.ugv.start_enu_m)
    assert 75 <= np.linalg.norm(s) <= 120 and s @ [np.sin(az), np.cos(az)] < 0


def test_overrides_dotted_and_dunder_and_round_trip():
    sc = load_scenario(
        "open-sky",
        seed=2,
        **{"imu.preset": "tactical", "uav__height_agl_m": 45.0},
        constellation="gnss",
    )
    assert (
        sc.imu.name == "tactical"
        and sc.uav.height_agl_m == 45.0
        and sc.systems == ("G", "E", "R", "C")
    )
    again = scenario_from_dict(sc.to_dict())
    assert again == sc
    assert dataclasses.is_dataclass(sc) and sc.frame.lat0_rad == pytest.approx(
        np.radians(sc.lat_deg)
    )


def test_file_and_values(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(
        'name = "mine"\nlat_deg = 40.0\nlon_deg = -80.0\nh_m = 300\nt_start_gps_s = 1330560000\n'
        '[site]\nmask = "building"\nwall_az_deg = 90.0\n[uav]\ntrajectory = "loiter"\n'
        "[ugv]\ngeofence_enu_m = [[0, 0], [5, 0], [5, 5]]\nstart_enu_m = [50.0, 50.0]\n"
    )
    sc = load_scenario(str(p), seed=9)
    assert (sc.lat_deg, sc.lon_deg, sc.h_m, sc.t_start_gps_s) == (40.0, -80.0, 300.0, 1330560000.0)
    assert sc.site.wall_az_deg == 90.0 and sc.ugv.geofence_enu_m == (
        ((0.0, 0.0), (5.0, 0.0), (5.0, 5.0)),
    )
    sc = load_scenario(str(p), slips=[[12.0, "G05"]])
    assert sc.slips == ((12.0, "G05"),)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("name = [", "bad TOML"),
        ("bogus = 1", "unknown key"),
        ("[uav]\nspeed = 3", "unknown key"),
        ("duration_s = -1", "duration_s"),
        ("gnss_hz = 30", "gnss_hz"),
        ("imu_hz = 100\ngnss_hz = 3", "whole number"),
        ("constellation = 'qzss'", "constellation"),
        ("[site]\nmask = 'forest'", "site.mask"),
        ("[imu]\npreset = 'navigation'", "imu"),
        ("duration_s = 'long'", "number"),
        ("[uav]\nheight_agl_m = 1.0", "ground"),
        ("slips = [[1.0]]", "slips"),
        ("[uav_gnss]\nmp_el_model = 'sin-el'", "mp_el_model"),
        ("[uav_gnss]\nphase_el_model = 'cos-el'", "phase_el_model"),
        ("frequencies = 'L1+L5'", "frequencies"),
        ("[uav_gnss]\norbit_error_rac_m = [0.3, -1.2, 0.7]", "sigmas"),
        ("[uav_gnss]\norbit_error_rac_m = [0.3, 1.2]", "3 items"),
        ("[uav_gnss]\nsat_clock_error_m = -0.5", "sigmas"),
        ("[uav]\nahrs_heading_sigma_deg = -2", "ahrs"),
        ("[expect]\ngnss_only_rms_3d_m = [5.0, 2.0]", "lo < hi"),
        ("[expect]\ngnss_only_rms_3d_m = [0.0, 2.0]", "lo < hi"),
        ("[expect]\ngnss_only_rms_3d_m = 3.0", "list"),
        ("[expect]\npdop_rms = [0.5, 2.0]", "at least 1"),
        ("[expect]\nruns = 0", "runs"),
        ("[expect]\nseeds = 8", "unknown key"),
    ],
)
def test_bad_input_is_a_one_line_scenario_error(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=match) as exc:
        load_scenario(str(p))
    assert "\n" not in str(exc.value)


def test_unknown_name_and_missing_file():
    with pytest.raises(ScenarioError, match="unknown scenario"):
        load_scenario("canyon")
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario("/nonexistent/x.toml")


def test_every_preset_states_its_gnss_only_expectation():
    """Each preset's [expect] table (derivation in its file, check in
    tests/integration/test_scenario_expectations.py) is loaded, typed and round-trips; a
    scenario without one has none."""
    for name in PRESETS:
        ex = load_scenario(name, seed=3).expect
        assert isinstance(ex, ExpectSpec) and (ex.runs, ex.duration_s, ex.max_pdop) == (
            8,
            300.0,
            10.0,
        )
        lo, hi = ex.gnss_only_rms_3d_m
        assert 0 < lo < hi and 1.0 <= ex.pdop_rms[0] < ex.pdop_rms[1]
        sc = load_scenario(name, seed=3)
        assert scenario_from_dict(sc.to_dict()).expect == ex
    # open sky: about a metre (broadcast errors); GPS behind walls: tens of metres
    assert load_scenario("open-sky").expect.gnss_only_rms_3d_m[1] < 2.0
    assert load_scenario("building").expect.gnss_only_rms_3d_m[0] >= 5.0
    assert Scenario().expect == ExpectSpec() and ExpectSpec().gnss_only_rms_3d_m is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        ex.runs = 3


def _sky(sc):
    from sitl_sim.scenario import nav_sky_counts

    return int(nav_sky_counts(sc, sc.t_start_gps_s, np.array([sc.lat_deg]),
                              np.array([sc.lon_deg]))[0])  # fmt: skip


def test_a_flight_under_a_station_file_is_flown_where_its_satellites_are():
    """ELKO's mixed navigation file holds only the ephemerides its Nevada station received:
    seed 612 draws a place in the Indian Ocean where 5 of them are above the mask (26 over
    Elko). The flight moves, by the seed's own stream, to a place with nearly the best sky
    (seed 607's place in Africa, 10 above the mask, moves too); a place the draw already
    gives a full sky (seed 600) stays; the global GPS file (an ephemeris for every
    satellite) keeps every drawn place."""
    from sitl_sim.scenario import NAV_ORIGIN_SHARE

    raw = {s: load_scenario("building", seed=s) for s in (600, 612)}
    moved = load_scenario("paper-building", seed=612, constellation="gnss")
    assert (moved.lat_deg, moved.lon_deg) != (raw[612].lat_deg, raw[612].lon_deg)
    at_raw = dataclasses.replace(moved, lat_deg=raw[612].lat_deg, lon_deg=raw[612].lon_deg)
    at_elko = dataclasses.replace(moved, lat_deg=40.9, lon_deg=-115.7)
    assert _sky(at_raw) <= 6 and _sky(moved) >= NAV_ORIGIN_SHARE * _sky(at_elko) >= 16
    assert moved == load_scenario("paper-building", seed=612, constellation="gnss")
    africa = load_scenario("paper-building", seed=607, constellation="gnss")
    assert africa.lat_deg != load_scenario("building", seed=607).lat_deg
    kept = load_scenario("paper-building", seed=600, constellation="gnss")
    assert (kept.lat_deg, kept.lon_deg) == (raw[600].lat_deg, raw[600].lon_deg)
    for s in (600, 612):
        gps = load_scenario("paper-building", seed=s, constellation="gps")
        assert (gps.lat_deg, gps.lon_deg) == (raw[s].lat_deg, raw[s].lon_deg)
