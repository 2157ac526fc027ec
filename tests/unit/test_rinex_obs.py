"""RINEX observation parser: real files (GEONET 0759, ARL:UT ARL1), synthetic records with
continuation lines and events, RINEX 2/3 round trips and malformed input."""

from __future__ import annotations

import datetime as dt
import gzip

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopnav_mav.core.gnss_time import datetime_from_gps_s, gps_s_from_datetime
from coopnav_mav.core.rinex_obs import parse_rinex_obs
from coopnav_mav.gnss_files import load_obs

from testkit import DATA_DIR as DATA  # noqa: E402

OBS_0759 = DATA / "gnss" / "rtklib" / "07590920.05o"
OBS_ARL1 = DATA / "gnss" / "gpstk" / "arlm200b.15o"


def _gps(*args) -> float:
    return gps_s_from_datetime(dt.datetime(*args, tzinfo=dt.UTC), "gps")


@pytest.fixture(scope="module")
def obs0759():
    return load_obs(OBS_0759)


@pytest.fixture(scope="module")
def arl1():
    return load_obs(OBS_ARL1)


# ------------------------------------------------------------------ real files


def test_0759_header(obs0759):
    h = obs0759.header
    assert h.version == 2.10 and h.system == "G" and h.marker_name == "0759"
    assert h.receiver_type == "TRIMBLE 5700" and h.antenna_type == "TRM29659.00"
    np.testing.assert_array_equal(h.approx_pos_ecef_m, (-3976219.5082, 3382372.5671, 3652512.9849))
    assert h.antenna_delta_hen_m == (0.0, 0.0, 0.0)
    assert h.obs_types["G"] == ("L1", "C1", "L2", "P2")
    assert h.interval_s == 30.0
    assert h.time_system == "GPS" and h.leap_seconds is None
    assert h.time_of_first_obs_gps_s == _gps(2005, 4, 2)


def test_0759_epochs(obs0759):
    eps = obs0759.epochs
    assert len(eps) == 120  # 30 s, 00:00:00 - 00:59:30
    t = np.array([e.t_gps_s for e in eps])
    assert t[0] == _gps(2005, 4, 2)
    # the receiver steers its time tags by a few ms (00:59:30.005 is printed)
    np.testing.assert_allclose(t[-1] - t[0], 3570.005, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.diff(t), 30.0, rtol=0, atol=0.002)
    n = np.array([e.n for e in eps])
    assert n.min() == 7 and n.max() == 9 and np.sum(n) == 948
    assert all(e.flag == 0 for e in eps)
    # three "RINEX FILE SPLICE" comment blocks are event-flag-4 records
    assert dict(obs0759.events) == {4: 3} and obs0759.slips == () and dict(obs0759.skipped) == {}


def test_0759_first_satellite_as_printed(obs0759):
    e = obs0759.epochs[0]
    assert e.sat_ids == ("G03", "G07", "G08", "G11", "G19", "G20", "G24", "G28")
    np.testing.assert_array_equal(
        e.values[0], [55923622.160, 24767686.375, 43647388.242, 24767684.822]
    )
    np.testing.assert_array_equal(e.lli[0], [0, 0, 4, 4])  # L2/P2 under anti-spoofing
    assert e.column("C1")[0] == 24767686.375 and np.all(np.isnan(e.column("P1")))
    assert e.line_no == 18


def test_0759_loss_of_lock_and_short_record(obs0759):
    e = obs0759.epochs[30]  # 00:15:00.001, line 288
    assert e.line_no == 288 and e.sat_ids[0] == "G03"
    # "  60416220.8711   25622603.521": L1 with LLI 1, C1, then a short line: no L2/P2
    assert e.values[0, 0] == 60416220.871 and e.lli[0, 0] == 1
    assert e.values[0, 1] == 25622603.521
    assert np.all(np.isnan(e.values[0, 2:]))
    lost = sum(int(np.sum(ep.lli[:, 0] & 1)) for ep in obs0759.epochs)
    assert lost == 10


def test_arl1_header_and_epochs(arl1):
    h = arl1.header
    assert h.version == 2.11 and h.marker_name == "ARL1" and h.receiver_type == "ITT MSN SAASM"
    np.testing.assert_array_equal(h.approx_pos_ecef_m, (-740289.9180, -5457071.7340, 3207245.5420))
    # ten types: the "# / TYPES OF OBSERV" record continues on a second line
    assert arl1.obs_types == ("L1", "L2", "C1", "C2", "P1", "P2", "D1", "D2", "S1", "S2")
    t = np.array([e.t_gps_s for e in arl1.epochs])
    assert len(t) == 120 and t[0] == _gps(2015, 7, 19, 1) and t[-1] == _gps(2015, 7, 19, 1, 59, 30)
    np.testing.assert_array_equal(np.diff(t), 30.0)
    # satellites per epoch as GPSTk's PRSolve_Required.exp lists them (DAT lines)
    assert [e.n for e in arl1.epochs[:6]] == [11, 11, 11, 11, 10, 10]
    assert arl1.epochs[-1].sat_ids == tuple(
        f"G{p:02d}" for p in (2, 5, 12, 13, 15, 18, 20, 21, 25, 26, 29)
    )


def test_arl1_values_as_printed(arl1):
    e = arl1.epochs[0]
    assert e.sat_ids[:3] == ("G02", "G05", "G06")
    want = [-16076728.089, -13055159.735, 22080729.847, np.nan, 22080729.472, 22080729.376]
    want += [-1326.938, -1033.976, 44.220, 49.040]
    np.testing.assert_array_equal(e.values[0], want)  # C2 is printed 0.000: no observation
    assert e.column("C2")[1] == 20568822.830
    g06 = arl1.epochs[2]  # epoch line 62; G06's lines 67-68 have LLI 1 everywhere
    assert g06.line_no == 62 and g06.sat_ids[2] == "G06"
    np.testing.assert_array_equal(g06.lli[2][~np.isnan(g06.values[2])], 1)
    assert g06.values[2, 4] == 25376834.526


def test_load_obs_gzip_and_errors(tmp_path):
    gz = tmp_path / "arlm200b.15o.gz"
    gz.write_bytes(gzip.compress(OBS_ARL1.read_bytes()))
    assert len(load_obs(gz).epochs) == 120
    with pytest.raises(FileNotFoundError):
        load_obs(tmp_path / "missing.15o")
    nav = DATA / "gnss" / "gpstk" / "arlm2000.15n"
    with pytest.raises(
        ValueError, match=r"arlm2000\.15n: line 1: file type 'N' is not observation"
    ):
        load_obs(nav)


# ------------------------------------------------------------------ synthetic RINEX 2

_HDR2 = [
    ("     2.11           OBSERVATION DATA    M (MIXED)", "RINEX VERSION / TYPE"),
    ("TEST", "MARKER NAME"),
    ("  1000000.0000  2000000.0000  3000000.0000", "APPROX POSITION XYZ"),
    ("        1.5000        0.0000        0.0000", "ANTENNA: DELTA H/E/N"),
    ("     7    C1    L1    D1    S1    P2    L2    S2", "# / TYPES OF OBSERV"),
    ("     1.000", "INTERVAL"),
    ("  2020     1     1     0     0    0.0000000     GPS", "TIME OF FIRST OBS"),
    ("    18", "LEAP SECONDS"),
    ("", "END OF HEADER"),
]


def _hline(body: str, label: str) -> str:
    return f"{body:<60}{label:<20}"


def _obs2(values, lli, ssi) -> list[str]:
    """RINEX 2 observation lines of one satellite: five F14.3+I1+I1 fields per line."""
    cells = []
    for v, ll, ss in zip(values, lli, ssi, strict=True):
        num = " " * 14 if np.isnan(v) else f"{v:14.3f}"
        cells.append(num + (str(ll) if ll else " ") + (str(ss) if ss else " "))
    return ["".join(cells[i : i + 5]).rstrip() for i in range(0, len(cells), 5)]


def _epoch2(sec: float, flag: int, sats: list[str], clock: str = "") -> list[str]:
    head = f" 20  1  1  0  0{sec:11.7f}  {flag}{len(sats):3d}"
    lines = []
    for i in range(0, max(len(sats), 1), 12):
        ids = "".join(sats[i : i + 12])
        lines.append((head if i == 0 else " " * 32) + ids)
    if clock:
        lines[0] = f"{lines[0]:<68}{clock}"
    return lines


def _rinex2_text():
    sats = [f"G{p:02d}" for p in range(1, 14)] + ["R07", "S20", " 15"]  # 16: two id lines
    rows = {s: np.arange(7) + 100.0 * k + 0.125 for k, s in enumerate(sats)}
    lines = [_hline(b, lab) for b, lab in _HDR2]
    lines += _epoch2(0.0, 0, sats, clock="-0.000123456")
    for s in sats:
        lli = [1, 0, 0, 0, 0, 5, 0] if s == "G02" else [0] * 7
        lines += _obs2(rows[s], lli, [7] * 7)
    # event flag 4 with two special records, one of them new observation types
    lines.append(" " * 28 + "4  2")
    lines.append(_hline("     3    C1    L1    P2", "# / TYPES OF OBSERV"))
    lines.append(_hline("types changed", "COMMENT"))
    lines += _epoch2(1.0, 1, ["G01", "G02"])  # power failure before this epoch
    lines += _obs2([1.0, 2.0, np.nan], [0, 0, 0], [0, 0, 0])
    lines += _obs2([4.0, 0.0, 6.0], [0, 0, 0], [0, 0, 0])  # 0.000 = no observation
    lines += _epoch2(1.0, 6, ["G02"])  # cycle-slip record at the same instant
    lines += _obs2([1.0, 0.0, 0.0], [0, 0, 0], [0, 0, 0])
    lines.append(" 20  1  1  0  0  2.0000000  5  0")  # external event, no records
    return "\n".join(lines) + "\n", rows


def test_rinex2_continuation_lines_events_and_type_change():
    text, rows = _rinex2_text()
    obs = parse_rinex_obs(text)
    assert obs.header.approx_pos_ecef_m == (1e6, 2e6, 3e6)
    assert obs.header.antenna_delta_hen_m == (1.5, 0.0, 0.0)
    assert obs.header.leap_seconds == 18
    assert len(obs.epochs) == 2 and dict(obs.events) == {4: 1, 5: 1}
    e0, e1 = obs.epochs
    # 16 satellites on two id lines; S20 (SBAS) skipped, blank system = GPS
    assert e0.sat_ids == tuple(f"G{p:02d}" for p in range(1, 14)) + ("R07", "G15")
    assert dict(obs.skipped) == {"S": 1}
    # seven types: each satellite's record continues on a second line
    assert obs.obs_types == ("C1", "L1", "D1", "S1", "P2", "L2", "S2")
    np.testing.assert_array_equal(e0.values[1], rows["G02"])
    np.testing.assert_array_equal(e0.lli[1], [1, 0, 0, 0, 0, 5, 0])
    np.testing.assert_array_equal(e0.ssi[14], 7)
    np.testing.assert_array_equal(e0.values[14], rows[" 15"])
    assert e0.rx_clock_offset_s == -0.000123456
    # after the event record the epoch has three types, in the union's columns
    assert e1.flag == 1 and e1.t_gps_s == _gps(2020, 1, 1, 0, 0, 1)
    np.testing.assert_array_equal(e1.column("C1"), [1.0, 4.0])
    np.testing.assert_array_equal(e1.column("L1"), [2.0, np.nan])
    np.testing.assert_array_equal(e1.column("P2"), [np.nan, 6.0])
    assert np.all(np.isnan(e1.column("D1")))
    assert len(obs.slips) == 1 and obs.slips[0].sat_ids == ("G02",)
    assert obs.slips[0].t_gps_s == e1.t_gps_s


def test_glonass_file_time_system_is_utc_plus_leap_seconds():
    text, _ = _rinex2_text()
    text = text.replace("     GPS         TIME OF FIRST OBS", "     GLO         TIME OF FIRST OBS")
    obs = parse_rinex_obs(text)
    assert obs.header.time_system == "GLO"
    assert obs.epochs[0].t_gps_s == _gps(2020, 1, 1) + 18  # header LEAP SECONDS


# ------------------------------------------------------------------ RINEX 3 round trip

_TYPES3 = {"G": ("C1C", "L1C", "D1C", "S1C", "C2W", "L2W"), "E": ("C1C", "L1C", "C5Q", "L5Q")}


def _rinex3_text(epochs) -> str:
    """A minimal RINEX 3.04 writer: ``epochs`` = [(t_gps_s, flag, [(sat, values, lli, ssi)])]."""
    lines = [_hline("     3.04           OBSERVATION DATA    M", "RINEX VERSION / TYPE")]
    lines.append(_hline("SYN3", "MARKER NAME"))
    for sysl, types in _TYPES3.items():
        lines.append(
            _hline(
                f"{sysl}  {len(types):3d} " + " ".join(f"{t:>3}" for t in types),
                "SYS / # / OBS TYPES",
            )
        )
    lines.append(_hline("  2021     3     1     0     0    0.0000000     GPS", "TIME OF FIRST OBS"))
    lines.append(_hline("", "END OF HEADER"))
    for t, flag, sats in epochs:
        d = datetime_from_gps_s(t)
        sec = d.second + d.microsecond * 1e-6
        head = f"> {d.year:4d} {d.month:02d} {d.day:02d} {d.hour:02d} {d.minute:02d}{sec:11.7f}  {flag}{len(sats):3d}"
        lines.append(head)
        for sat, values, lli, ssi in sats:
            cells = []
            for v, ll, ss in zip(values, lli, ssi, strict=True):
                num = " " * 14 if np.isnan(v) else f"{v:14.3f}"
                cells.append(num + (str(ll) if ll else " ") + (str(ss) if ss else " "))
            lines.append((sat + "".join(cells)).rstrip())
    return "\n".join(lines) + "\n"


def test_rinex3_mixed_record_round_trip():
    t0 = _gps(2021, 3, 1, 0, 0, 30)
    g = (np.array([2.1e7, 1.1e8, -1234.5, 45.25, 2.1e7 + 3.5, 8.6e7]), [0, 1, 0, 0, 0, 4], [8] * 6)
    e = (np.array([2.3e7, np.nan, 2.3e7 + 1.0, 9.1e7]), [0, 0, 0, 0], [6, 0, 6, 6])
    text = _rinex3_text([(t0, 0, [("G05", *g), ("E11", *e), ("S23", *g), ("C21", *e)])])
    obs = parse_rinex_obs(text)
    assert obs.obs_types == ("C1C", "L1C", "D1C", "S1C", "C2W", "L2W", "C5Q", "L5Q")
    ep = obs.epochs[0]
    assert ep.t_gps_s == t0 and ep.sat_ids == ("G05", "E11")
    np.testing.assert_array_equal(ep.values[0, :6], g[0])
    assert np.all(np.isnan(ep.values[0, 6:]))
    np.testing.assert_array_equal(ep.lli[0, :6], g[1])
    np.testing.assert_array_equal(ep.column("C5Q")[1], e[0][2])
    np.testing.assert_array_equal(ep.ssi[1, [0, 1, 6, 7]], [6, 0, 6, 6])
    # BeiDou has no SYS / # / OBS TYPES line: its rows are skipped, like SBAS
    assert dict(obs.skipped) == {"C": 1, "S": 1}


_value = st.one_of(st.just(float("nan")), st.integers(-(10**11), 10**11).map(lambda k: k / 1000.0))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(1, 32),
            st.lists(_value, min_size=6, max_size=6),
            st.lists(st.integers(0, 7), min_size=6, max_size=6),
            st.lists(st.integers(0, 9), min_size=6, max_size=6),
        ),
        min_size=1,
        max_size=14,
        unique_by=lambda r: r[0],
    ),
    st.integers(0, 86399),
)
def test_rinex3_round_trip_property(rows, sec):
    t = _gps(2021, 3, 1) + sec
    sats = [(f"G{p:02d}", np.array(v), ll, ss) for p, v, ll, ss in rows]
    obs = parse_rinex_obs(_rinex3_text([(t, 0, sats)]))
    ep = obs.epochs[0]
    assert ep.t_gps_s == t and ep.sat_ids == tuple(s[0] for s in sats)
    want = np.array([s[1] for s in sats])
    want[want == 0.0] = np.nan  # 0.000 means "no observation"
    np.testing.assert_array_equal(ep.values[:, :6], want)
    np.testing.assert_array_equal(ep.lli[:, :6], [s[2] for s in sats])
    np.testing.assert_array_equal(ep.ssi[:, :6], [s[3] for s in sats])


# ------------------------------------------------------------------ malformed input


def _bad(text: str, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern) as info:
        parse_rinex_obs(text)
    assert "\n" not in str(info.value)


def test_malformed_value_names_its_line():
    text = OBS_0759.read_text()
    lines = text.splitlines()
    lines[19] = lines[19][:20] + "7x" + lines[19][22:]  # G07's C1 in the first epoch
    _bad("\n".join(lines), r"^line 20: bad observation value '247x1933.475' for C1$")


def test_malformed_lli_names_its_line():
    text, _ = _rinex2_text()
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("       200.125"))
    lines[k] = lines[k][:14] + "X" + lines[k][15:]
    _bad("\n".join(lines), rf"^line {k + 1}: bad LLI 'X' for C1$")


def test_malformed_records():
    text = OBS_ARL1.read_text()
    lines = text.splitlines()
    bad_epoch = lines.copy()
    bad_epoch[15] = " 15  7 1x  1  0  0.0000000  0 11G 2G 5G 6G10G12G13G15G20G21G25G29"
    _bad("\n".join(bad_epoch), r"^line 16: bad epoch time")
    _bad("\n".join(lines[:40]), r"^line 41: file ends inside an epoch record")
    shifted = lines[:16] + lines[17:]  # a record line lost: the next epoch line is misread
    _bad("\n".join(shifted), r"^line \d+: (not an epoch record|bad )")
    _bad("\n".join(lines[:14]), "no END OF HEADER")
    count = text.replace("    10    L1    L2    C1", "    11    L1    L2    C1")
    _bad(count, r"^line 15: 11 observation types announced for the file, 10 listed$")
    _bad("garbage\n", r"^line 1: not a RINEX file")
    _bad("1.0 COMPACT RINEX FORMAT\n", "Hatanaka")
    sat = lines.copy()
    sat[15] = sat[15][:35] + "Gx5" + sat[15][38:]
    _bad("\n".join(sat), r"^line 16: bad satellite id 'Gx5'")
    v3 = _rinex3_text([(_gps(2021, 3, 1), 0, [("G05", np.ones(6), [0] * 6, [0] * 6)])])
    _bad(v3.replace("  0  1\n", "  0  2\n"), r"^line \d+: file ends inside an epoch record")
    _bad(v3.replace("G05", ">05"), r"epoch record where satellite 1 of 1 was expected")
    _bad(v3.replace("  0  1\n", "  9  1\n"), r"unknown epoch flag 9")
    with pytest.raises(TypeError):
        parse_rinex_obs(OBS_ARL1.read_bytes())  # type: ignore[arg-type]
