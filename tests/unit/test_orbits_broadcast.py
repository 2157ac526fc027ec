"""Broadcast ephemerides (RINEX 2/3) against textbook values, Google GSDC and IGS/CODE orbits."""

from __future__ import annotations

import csv

import numpy as np
import pymap3d
import pytest

from coopnav_mav.core.gnss_time import gps_s_from_iso
from coopnav_mav.core.orbits import (
    C_MPS,
    MU_GPS_M3PS2,
    OMEGA_E_WGS84_RPS,
    BroadcastEphemeris,
    is_bds_geo,
    parse_rinex_nav,
    parse_sp3,
    transmit_states,
)
from coopnav_mav.core.orbits.kepler import KeplerRecords, kepler_states

from testkit import DATA_DIR

GNSS = DATA_DIR / "gnss"


def _text(rel: str) -> str:
    return (GNSS / rel).read_text()


_cache: dict[str, BroadcastEphemeris] = {}


def _nav(rel: str, **kw) -> BroadcastEphemeris:
    key = rel + repr(sorted(kw.items()))
    if key not in _cache:
        _cache[key] = parse_rinex_nav(_text(rel), **kw)
    return _cache[key]


def test_kepler_textbook_case():
    """georinex test_kepler: GPS week 910, t = 403272.93 s, expected ECEF to 1 m."""
    week, toe = 910, 410400.0
    elems = {
        "toe_sow_s": toe, "sqrt_a_sqrtm": 5153.53571, "ecc": 4.27323824e-3,
        "crc_m": 282.28125, "crs_m": -132.71875, "cus_rad": 5.31412661e-6,
        "cuc_rad": -6.60121440e-6, "cic_rad": 9.8720193e-8, "cis_rad": -3.9115548e-8,
        "delta_n_rps": 4.3123e-9, "omega0_rad": 2.29116688, "argp_rad": -0.88396725,
        "i0_rad": 0.97477102, "omega_dot_rps": -8.025691e-9, "idot_rps": -4.23946e-10,
        "m0_rad": 2.24295542, "toe_gps_s": week * 604800 + toe, "toc_gps_s": week * 604800 + toe,
        "af0_s": 0.0, "af1_sps": 0.0, "af2_sps2": 0.0, "tgd_s": 0.0, "health": 0.0,
        "iode": 0.0, "preference": 0.0, "half_window_s": 7200.0, "mu_m3ps2": MU_GPS_M3PS2,
        "omega_e_rps": OMEGA_E_WGS84_RPS, "geo": False,
    }  # fmt: skip
    rec = KeplerRecords.from_columns(["G01"], {k: [v] for k, v in elems.items()})
    pos, vel, _, _ = kepler_states(rec, np.array([week * 604800 + 403272.93]))
    np.testing.assert_allclose(pos[0], [-5678411.01, -24923962.9, 7056518.87], rtol=0, atol=1.0)
    # the analytic velocity is the derivative of the position model
    h = 0.5
    p2, *_ = kepler_states(rec, np.array([week * 604800 + 403272.93 + h]))
    p1, *_ = kepler_states(rec, np.array([week * 604800 + 403272.93 - h]))
    np.testing.assert_allclose(vel[0], (p2[0] - p1[0]) / (2 * h), rtol=0, atol=1e-3)


def _gsdc_gps_l1() -> list[dict[str, str]]:
    with (GNSS / "gnss_lib_py" / "gsdc2022_device_gnss.csv").open() as f:
        return [r for r in csv.DictReader(f) if r["SignalType"] == "GPS_L1"]


def _xyz(row: dict[str, str], fmt: str) -> np.ndarray:
    return np.array([float(row[fmt.format(a)]) for a in "XYZ"])


def test_gsdc_positions_clock_azel():
    """Google's SV states are at the transmit time (sat-clock corrected), ECEF of that
    instant; their SvClockBiasMeters includes the L1 TGD."""
    eph = _nav("gnss_lib_py/brdc1190.21n", apply_group_delay=True)
    eph_if = _nav("gnss_lib_py/brdc1190.21n")
    rows = _gsdc_gps_l1()
    assert len(rows) >= 30
    worst = np.zeros(5)
    for r in rows:
        sid = f"G{int(r['Svid']):02d}"
        t_sv = float(r["ReceivedSvTimeNanosSinceGpsEpoch"]) * 1e-9
        t_tx = t_sv - eph.states(t_sv, [sid]).clk_bias_s[0]
        st = eph.states(t_tx, [sid])
        assert st.valid[0]
        d_pos = np.linalg.norm(st.pos_ecef_m[0] - _xyz(r, "SvPosition{}EcefMeters"))
        d_vel = np.linalg.norm(st.vel_ecef_mps[0] - _xyz(r, "SvVelocity{}EcefMetersPerSecond"))
        d_clk = C_MPS * st.clk_bias_s[0] - float(r["SvClockBiasMeters"])
        d_clk_if = C_MPS * eph_if.states(t_tx, [sid]).clk_bias_s[0] - float(r["SvClockBiasMeters"])
        lat, lon, h = pymap3d.ecef2geodetic(*_xyz(r, "WlsPosition{}EcefMeters"))
        az, el, _ = pymap3d.ecef2aer(*st.pos_ecef_m[0], lat, lon, h)
        d_az = (az - float(r["SvAzimuthDegrees"]) + 180) % 360 - 180
        d_el = el - float(r["SvElevationDegrees"])
        worst = np.maximum(worst, np.abs([d_pos, d_vel, d_clk, d_az, d_el]))
        assert abs(d_clk_if) < 8.0  # without TGD: off by c*TGD, a few metres
    assert worst[0] < 0.05, worst  # measured: 2 mm (brief allows 5 m)
    assert worst[1] < 0.01, worst
    assert worst[2] < 0.01, worst  # measured: 1e-6 m
    assert worst[3] < 0.1 and worst[4] < 0.1, worst


def test_gsdc_reference_table_and_transmit_states():
    """README table (first epoch) via transmit_states from Google's WLS position."""
    eph = _nav("gnss_lib_py/brdc1190.21n", apply_group_delay=True)
    rows = [r for r in _gsdc_gps_l1() if r["utcTimeMillis"] == "1619735725999"]
    ids = [f"G{int(r['Svid']):02d}" for r in rows]
    assert {"G02", "G05", "G06", "G12", "G19", "G24", "G25"} <= set(ids)
    rx = np.array([-2696236.766, -4297680.734, 3852385.341])
    t_rx = float(rows[0]["ArrivalTimeNanosSinceGpsEpoch"]) * 1e-9
    st, tau = transmit_states(eph, rx, t_rx, ids)
    ref = {"G02": (-2600140.391, -16940316.348, 20934409.434, -179889.356),
           "G05": (-5138415.925, -25635749.141, -4235201.040, -12138.393),
           "G19": (18512055.169, -16314472.375, 9393450.556, -1921.309),
           "G25": (-14950837.638, -5654566.812, 20991149.041, 38371.295)}  # fmt: skip
    for sid, (x, y, z, clk_m) in ref.items():
        i = ids.index(sid)
        np.testing.assert_allclose(st.pos_ecef_m[i], [x, y, z], rtol=0, atol=0.05)
        assert abs(C_MPS * st.clk_bias_s[i] - clk_m) < 0.01
    # c tau = corrected pseudorange up to the common receiver clock (Google's iono/tropo)
    pr = np.array([float(r["RawPseudorangeMeters"]) for r in rows])
    atm = np.array([float(r["IonosphericDelayMeters"]) + float(r["TroposphericDelayMeters"])
                    for r in rows])  # fmt: skip
    resid = C_MPS * tau - (pr + C_MPS * st.clk_bias_s - atm)
    assert np.ptp(resid) < 20.0  # phone code noise and multipath: ~10 m measured


def test_broadcast_vs_igs_final_orbit_whole_day():
    eph = _nav("rtklib/brdc1820.10n")
    sp3 = parse_sp3(_text("rtklib/igs15904.sp3"))
    assert eph.rejected == 1  # the mislabelled healthy "G01" record at 06:00
    ids = tuple(f"G{i:02d}" for i in range(1, 33))
    t0, t1 = sp3.coverage()
    err, dclk = [], []
    for t in np.arange(t0, t1 + 1, 900.0):
        a, b = eph.states(t, ids), sp3.states(t, ids)
        m = a.valid & b.valid
        err.append(np.linalg.norm(a.pos_ecef_m[m] - b.pos_ecef_m[m], axis=1))
        c = a.clk_bias_s[m] - b.clk_bias_s[m]
        dclk.append(c[np.isfinite(c)])
    err = np.concatenate(err)
    dclk = np.concatenate(dclk) * C_MPS
    assert len(err) > 2500
    rms = np.sqrt(np.mean(err**2))
    assert rms < 5.0, rms  # measured 1.87 m (APC vs CoM included), max 5.7 m
    assert np.max(err) < 15.0
    assert np.sqrt(np.mean((dclk - np.mean(dclk)) ** 2)) < 3.0  # measured 1.1 m


@pytest.mark.parametrize(
    ("rel", "iso"),
    [("georinex/ELKO00USA_R_20182100000_01D_MN.rnx", "2018-07-29T12:00:00"),
     ("gnss_lib_py/BRDM00DLR_S_20230730000_01D_MN.rnx", "2023-03-14T00:30:00")],
)  # fmt: skip
def test_mixed_rinex3_all_systems(rel, iso):
    eph = _nav(rel)
    t = gps_s_from_iso(iso, "gps")
    lo, hi = eph.coverage()
    assert lo < t < hi
    st = eph.states(t)
    for sysl in "GREC":
        m = np.array([s[0] == sysl for s in st.sat_ids]) & st.valid
        assert m.any(), sysl
        r = np.linalg.norm(st.pos_ecef_m[m], axis=1)
        assert np.all(np.isfinite(st.pos_ecef_m[m])) and np.all(np.isfinite(st.clk_bias_s[m]))
        assert np.all((r > 25.0e6) & (r < 42.5e6)), (sysl, r)


def test_elko_counts_and_galileo_inav_preference():
    eph = _nav("georinex/ELKO00USA_R_20182100000_01D_MN.rnx")
    assert eph.version == pytest.approx(3.03)
    kinds = {s: sum(1 for x in eph.kepler.sat_ids if x[0] == s) for s in "GEC"}
    # file: G 225, E 1293, C 106; one corrupt C16 record (sqrtA 1092) fails the check
    assert kinds == {"G": 225, "E": 1293, "C": 105}
    assert len(eph.glonass) == 494
    e04 = [i for i, s in enumerate(eph.kepler.sat_ids) if s == "E04"]
    assert len(e04) == 33  # every E04 record of the file: 17 epochs, I/NAV and F/NAV
    assert len(set(eph.kepler.toe_gps_s[e04])) == 17
    # when both message types exist at the same toe, the I/NAV record (preference 0) wins
    t = gps_s_from_iso("2018-07-29T00:05:00", "gps")
    k = eph._rows(("E04",), np.array([t]))[0][0]
    assert k >= 0 and eph.kepler.preference[k] == 0.0
    assert not any(is_bds_geo(s) for s in eph.sat_ids)  # no GEO in this file


def test_brdm_vs_code_rapid_orbit():
    eph = _nav("gnss_lib_py/BRDM00DLR_S_20230730000_01D_MN.rnx")
    assert eph.skipped == {"J": 6, "I": 6, "S": 6}
    assert len(eph.kepler) == 18 and len(eph.glonass) == 7
    sp3 = parse_sp3(_text("gnss_lib_py/COD0OPSRAP_20230730000_01D_05M_ORB.SP3"))
    ids = ("G01", "G02", "E01", "E02", "R01", "R02")
    worst = np.zeros(len(ids))
    for hm in ("00:00", "00:05", "00:10"):
        t = gps_s_from_iso(f"2023-03-14T{hm}:00", "gps")
        a, b = eph.states(t, ids), sp3.states(t, ids)
        assert a.valid.all() and b.valid.all()
        worst = np.maximum(worst, np.linalg.norm(a.pos_ecef_m - b.pos_ecef_m, axis=1))
    # measured: G 1.5/0.8 m, E 0.9/0.8 m, R 3.0/3.4 m
    assert np.all(worst[:4] < 5.0), worst
    assert np.all(worst[4:] < 10.0), worst


def test_brdm_galileo_records_with_blank_fields_parse():
    """georinex returned NaN for these (blank trailing fields); fixed columns do not."""
    eph = _nav("gnss_lib_py/BRDM00DLR_S_20230730000_01D_MN.rnx")
    e = [i for i, s in enumerate(eph.kepler.sat_ids) if s[0] == "E"]
    assert len(e) == 6
    assert np.all(np.isfinite(eph.kepler.sqrt_a_sqrtm[e]))
    np.testing.assert_allclose(eph.kepler.tgd_s[e[0]], 2.328306436539e-10)


def test_beidou_geo_model():
    """C01/C02 are GEOs: the tilted-frame transform must put them on the equator at
    geostationary radius, hovering near their slots (C01 ~140E, C02 ~80E)."""
    eph = _nav("gnss_lib_py/BRDM00DLR_S_20230730000_01D_MN.rnx")
    t = gps_s_from_iso("2023-03-14T01:00:00", "gps")
    st = eph.states(t, ["C01", "C02"])
    assert st.valid.all()
    lat, lon, _ = pymap3d.ecef2geodetic(*st.pos_ecef_m.T)
    assert np.all(np.abs(lat) < 2.0)
    assert abs(lon[0] - 140.0) < 6.0 and abs(lon[1] - 80.0) < 6.0
    np.testing.assert_allclose(np.linalg.norm(st.pos_ecef_m, axis=1), 42.16e6, rtol=0, atol=85e3)
    assert np.all(np.linalg.norm(st.vel_ecef_mps, axis=1) < 200.0)  # nearly fixed in ECEF
    h = 0.5
    d = (eph.states(t + h, ["C01"]).pos_ecef_m - eph.states(t - h, ["C01"]).pos_ecef_m) / (2 * h)
    np.testing.assert_allclose(st.vel_ecef_mps[0], d[0], rtol=0, atol=1e-4)


def test_glonass_velocity_and_clock():
    eph = _nav("gnss_lib_py/BRDM00DLR_S_20230730000_01D_MN.rnx")
    t = gps_s_from_iso("2023-03-14T00:20:00", "gps")  # 5 min after R01's tb = 00:15 UTC
    st = eph.states(t, ["R01"])
    h = 0.5
    d = (eph.states(t + h, ["R01"]).pos_ecef_m - eph.states(t - h, ["R01"]).pos_ecef_m) / (2 * h)
    np.testing.assert_allclose(st.vel_ecef_mps[0], d[0], rtol=0, atol=1e-4)
    assert st.clk_bias_s[0] == pytest.approx(2.470612525940e-05, abs=1e-12)  # GammaN = 0
    assert eph.glonass_channel["R02"] == -4


_R3_G = (
    "     3.04           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE\n"
    "                                                            END OF HEADER\n"
)


def test_glued_fields_and_fixed_columns():
    rec = (
        "G01 2023 03 14 00 00 00 2.030883915722e-04-3.865352482535e-12 0.000000000000e+00\n"
        "     1.200000000000e+01-7.940625000000e+01 3.783729036073e-09 2.407791404577e+00\n"
        "    -4.297122359276e-06 1.251155254431e-02 6.118789315224e-06 5.153655818939e+03\n"
        "     1.728000000000e+05-5.587935447693e-09-2.637111594763e+00-1.918524503708e-07\n"
        "     9.897955881821e-01 2.768750000000e+02 9.405539660537e-01-7.681391389355e-09\n"
        "    -1.153619481453e-10 1.000000000000e+00 2.253000000000e+03 0.000000000000e+00\n"
        "     2.000000000000e+00 0.000000000000e+00 4.656612873077e-09 1.200000000000e+01\n"
        "     1.656180000000e+05 4.000000000000e+00\n"
    )
    eph = parse_rinex_nav(_R3_G + rec)
    assert eph.sat_ids == ("G01",)
    assert eph.kepler.af1_sps[0] == pytest.approx(-3.865352482535e-12)
    assert eph.kepler.crs_m[0] == pytest.approx(-79.40625, abs=1e-12)
    assert eph.kepler.omega0_rad[0] == pytest.approx(-2.637111594763)
    t = gps_s_from_iso("2023-03-14T00:30:00", "gps")
    assert eph.states(t).valid[0]
    # fit interval 4 h -> usable 2 h either side of toe, no further
    assert not eph.states(t + 2 * 3600).valid[0]
    lo, hi = eph.coverage()
    assert hi - lo == pytest.approx(4 * 3600, abs=1e-6)


def test_rinex2_glonass_nav_matches_rinex3():
    r3 = (
        "R01 2023 03 14 00 15 00 2.470612525940e-05 0.000000000000e+00 1.728300000000e+05\n"
        "     5.763751464844e+03-1.299090385437e+00 0.000000000000e+00 0.000000000000e+00\n"
        "     1.183432617188e+04 2.693783760071e+00-9.313225746155e-10 1.000000000000e+00\n"
        "     2.185887109375e+04-1.114941596985e+00-2.793967723846e-09 0.000000000000e+00\n"
    )
    r2 = (
        "     2.11           G: GLONASS NAV DATA                     RINEX VERSION / TYPE\n"
        "                                                            END OF HEADER\n"
        " 1 23  3 14  0 15  0.0 0.247061252594D-04 0.000000000000D+00 0.172830000000D+06\n"
        "    0.576375146484D+04-0.129909038544D+01 0.000000000000D+00 0.000000000000D+00\n"
        "    0.118343261719D+05 0.269378376007D+01-0.931322574615D-09 0.100000000000D+01\n"
        "    0.218588710937D+05-0.111494159698D+01-0.279396772385D-08 0.000000000000D+00\n"
    )
    a, b = parse_rinex_nav(_R3_G + r3), parse_rinex_nav(r2)
    assert a.sat_ids == b.sat_ids == ("R01",)
    t = gps_s_from_iso("2023-03-14T00:25:00", "gps")
    np.testing.assert_allclose(a.states(t).pos_ecef_m, b.states(t).pos_ecef_m, rtol=0, atol=1e-3)
    # tb is UTC: 00:15 UTC is 00:15:18 GPS in 2023
    assert b.glonass.tb_gps_s[0] == pytest.approx(
        gps_s_from_iso("2023-03-14T00:15:18", "gps"), abs=1e-6
    )


def test_unsupported_systems_are_counted_not_fatal():
    rec = (
        "S22 2023 03 14 00 00 48 0.000000000000e+00 0.000000000000e+00 1.728670000000e+05\n"
        "    -3.389392800000e+04 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00\n"
        "     2.508018800000e+04 0.000000000000e+00 0.000000000000e+00 3.276700000000e+04\n"
        "     0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 3.000000000000e+00\n"
    )
    eph = parse_rinex_nav(_R3_G + rec)
    assert eph.skipped == {"S": 1} and eph.sat_ids == ()
    st = eph.states(1e9, ["S22", "G01"])
    assert not st.valid.any()


@pytest.mark.parametrize(
    ("text", "match"),
    [("", "not a RINEX file"), ("garbage\nmore garbage\n", "not a RINEX file"),
     ("     3.04           O: OBSERVATION DATA M                   RINEX VERSION / TYPE\n",
      "not navigation"),
     ("     3.04           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE\n",
      "END OF HEADER"),
     (_R3_G, "no navigation records"),
     ("     4.01           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE\n",
      "not supported"),
     (_R3_G + "G01 2023 03 14 00 00 00 2.03088391572xe-04\n", "bad number")],
)  # fmt: skip
def test_bad_input_is_one_line_value_error(text, match):
    with pytest.raises(ValueError, match=match) as exc:
        parse_rinex_nav(text)
    assert "\n" not in str(exc.value)


def test_outside_coverage_is_invalid():
    eph = _nav("gnss_lib_py/brdc1190.21n")
    lo, hi = eph.coverage()
    for t in (lo - 10.0, hi + 10.0):
        st = eph.states(t)
        assert not st.valid.any() and np.isnan(st.pos_ecef_m).all()
    st, tau = transmit_states(eph, np.array([6378137.0, 0, 0]), hi + 3600.0)
    assert not st.valid.any() and np.isnan(tau).all()


def test_unhealthy_excluded_by_default():
    text = _text("rtklib/brdc1820.10n")
    t = gps_s_from_iso("2010-07-01T12:00:00", "gps")
    assert not parse_rinex_nav(text).states(t, ["G01"]).valid[0]  # G01 (SVN49) health 63
    st = parse_rinex_nav(text, exclude_unhealthy=False).states(t, ["G01"])
    assert st.valid[0]


def test_mislabelled_record_is_rejected_not_used():
    """brdc1820.10n's healthy "G01" at 06:00 is another satellite's orbit.  Including the
    (genuinely unhealthy) G01 records, G01 must follow the IGS orbit through 06:00."""
    eph = parse_rinex_nav(_text("rtklib/brdc1820.10n"), exclude_unhealthy=False)
    sp3 = parse_sp3(_text("rtklib/igs15904.sp3"))
    for hm in ("05:00", "06:00", "07:00"):
        t = gps_s_from_iso(f"2010-07-01T{hm}:00", "gps")
        d = eph.states(t, ["G01"]).pos_ecef_m[0] - sp3.states(t, ["G01"]).pos_ecef_m[0]
        assert np.linalg.norm(d) < 5.0, (hm, d)
