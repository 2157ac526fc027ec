"""GPS almanacs (YUMA, SEM): parsing against GPSTk's dump, week rollover, positions."""

from __future__ import annotations

import datetime as dt
import re

import numpy as np
import pytest

from coopnav_mav.core.gnss_time import gps_s_from_datetime
from coopnav_mav.core.orbits import AlmanacOrbit, parse_sem, parse_yuma

from testkit import DATA_DIR

ALM = DATA_DIR / "almanac"

NOV_2006 = gps_s_from_datetime(dt.datetime(2006, 11, 20))
JAN_2007 = gps_s_from_datetime(dt.datetime(2007, 1, 15))
MAY_2015 = gps_s_from_datetime(dt.datetime(2015, 5, 1))


def _yuma() -> AlmanacOrbit:
    return parse_yuma((ALM / "test_input_yuma377.txt").read_text(), week_hint=NOV_2006)


def _gpstk_dump() -> dict[int, dict[str, float]]:
    out: dict[int, dict[str, float]] = {}
    cur: dict[str, float] = {}
    for line in (ALM / "test_output_Yuma_T.exp").read_text().splitlines():
        m = re.match(r"\s*ORB/CLK ALMANAC PARAMETERS FOR GPS\s+(\d+)", line)
        if m:
            cur = out.setdefault(int(m.group(1)), {})
            continue
        m = re.match(r"(AHalf|af1|af0|Omega0|e|deltai|Omega_Dot|w|M0)\s+(\S+)", line)
        if m:
            cur[m.group(1)] = float(m.group(2))
        m = re.match(r"Health\s+0x([0-9A-Fa-f]+)", line)
        if m:
            cur["Health"] = int(m.group(1), 16)
        m = re.match(r"Orbit Epoch:.*\s(\d+)\s+(\d+)\s+GPS", line)
        if m:
            cur["week"], cur["sow"] = int(m.group(1)), float(m.group(2))
    return out


def test_yuma_fields_match_gpstk_dump():
    alm = parse_yuma((ALM / "test_input_yuma377.txt").read_text())  # week as written
    ref = _gpstk_dump()
    assert len(ref) == 30 and len(alm.records) == 30
    rec = alm.records
    for prn, want in ref.items():
        i = rec.sat_ids.index(f"G{prn:02d}")
        got = {
            "AHalf": rec.sqrt_a_sqrtm[i], "af1": rec.af1_sps[i], "af0": rec.af0_s[i],
            "Omega0": rec.omega0_rad[i], "e": rec.ecc[i], "deltai": rec.i0_rad[i] - 0.3 * np.pi,
            "Omega_Dot": rec.omega_dot_rps[i], "w": rec.argp_rad[i], "M0": rec.m0_rad[i],
        }  # fmt: skip
        for k, v in got.items():
            assert v == pytest.approx(want[k], rel=2e-8, abs=1e-20), (prn, k)
        assert rec.health[i] == want["Health"]
        assert rec.toe_sow_s[i] == want["sow"] and want["week"] == 377
        assert rec.toe_gps_s[i] == 377 * 604800 + 319488  # no hint: literal, as GPSTk


def test_week_rollover_resolution():
    assert _yuma().week == 1401
    sem = parse_sem((ALM / "test_input_sem387.txt").read_text(), week_hint=JAN_2007)
    assert sem.week == 1411
    y819 = parse_yuma((ALM / "test_input_gps_almanac.txt").read_text(), week_hint=MAY_2015)
    assert y819.week == 1843
    # a hint a few months off still picks the same era
    assert parse_sem((ALM / "test_input_sem387.txt").read_text(), week_hint=MAY_2015).week in (
        1411,
        2435,
    )
    assert (
        parse_sem(
            (ALM / "test_input_sem387.txt").read_text(),
            week_hint=gps_s_from_datetime(dt.datetime(2008, 1, 1)),
        ).week
        == 1411
    )


def test_sem_parse_and_units():
    sem = parse_sem((ALM / "test_input_sem387.txt").read_text(), week_hint=JAN_2007)
    # the SEM file holds 30 records (its header count is 30; README's "32" is PRN 1's SVN)
    assert len(sem.records) == 30
    i = sem.records.sat_ids.index("G01")
    assert sem.records.ecc[i] == pytest.approx(0.67005157470703e-2)
    assert sem.records.i0_rad[i] == pytest.approx((0.30 + 0.14945983886719e-1) * np.pi)
    assert sem.records.omega_dot_rps[i] == pytest.approx(-0.24774635676295e-8 * np.pi)
    assert sem.records.toe_sow_s[i] == 589824.0
    assert sem.records.health[sem.records.sat_ids.index("G04")] == 63


@pytest.mark.parametrize(
    ("fname", "parser", "hint", "n"),
    [("test_input_yuma377.txt", parse_yuma, NOV_2006, 30),
     ("test_input_sem387.txt", parse_sem, JAN_2007, 30),
     ("test_input_gps_almanac.txt", parse_yuma, MAY_2015, 31)],
)  # fmt: skip
def test_almanac_positions(fname, parser, hint, n):
    alm = parser((ALM / fname).read_text(), week_hint=hint)
    assert len(alm.records) == n
    toa = float(alm.records.toe_gps_s[0])
    st = alm.states(toa + 3 * 3600.0)
    healthy = alm.records.health == 0
    assert st.valid.sum() == len(set(np.array(alm.records.sat_ids)[healthy]))
    r = np.linalg.norm(st.pos_ecef_m, axis=1)
    a = np.array([alm.records.sqrt_a_sqrtm[alm.records.sat_ids.index(s)] ** 2 for s in st.sat_ids])
    e = np.array([alm.records.ecc[alm.records.sat_ids.index(s)] for s in st.sat_ids])
    v = st.valid
    assert np.all(np.abs(a[v] - 26_560e3) < 100e3)
    assert np.all((r[v] >= a[v] * (1 - e[v]) - 1.0) & (r[v] <= a[v] * (1 + e[v]) + 1.0))
    assert np.all(np.isfinite(st.clk_bias_s[st.valid]))
    h = 0.5
    d = (alm.states(toa + h).pos_ecef_m - alm.states(toa - h).pos_ecef_m) / (2 * h)
    np.testing.assert_allclose(alm.states(toa).vel_ecef_mps, d, rtol=0, atol=1e-3)


def test_coverage_and_unhealthy():
    alm = _yuma()
    lo, hi = alm.coverage()
    toa = float(alm.records.toe_gps_s[0])
    assert lo == toa - 7 * 86400 and hi == toa + 7 * 86400
    assert not alm.states(hi + 60.0).valid.any()
    sick = [s for s, h in zip(alm.records.sat_ids, alm.records.health, strict=True) if h]
    assert sick and not alm.states(toa, sick).valid.any()
    loose = parse_yuma(
        (ALM / "test_input_yuma377.txt").read_text(), NOV_2006, exclude_unhealthy=False
    )
    assert loose.states(toa, sick).valid.all()


@pytest.mark.parametrize(
    ("parser", "text", "match"),
    [(parse_yuma, "", "not a YUMA"), (parse_yuma, "ID: 01\nHealth: 000\n", "lacks"),
     (parse_yuma, "ID: 0x\n", "bad number"), (parse_sem, "", "not a SEM"),
     (parse_sem, "garbage\nfoo bar\nbaz\n", "not a SEM"),
     (parse_sem, "1 X\n387 589824\n1 2 3\n", "multiple of 14")],
)  # fmt: skip
def test_bad_almanac_is_one_line_value_error(parser, text, match):
    with pytest.raises(ValueError, match=match) as exc:
        parser(text)
    assert "\n" not in str(exc.value)
