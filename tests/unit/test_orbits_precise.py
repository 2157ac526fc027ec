"""SP3 precise orbits: parsing, Lagrange interpolation, velocities, clocks."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav_mav.core.orbits import C_MPS, PreciseOrbit, parse_sp3

from testkit import DATA_DIR

GNSS = DATA_DIR / "gnss"

_cache: dict[str, PreciseOrbit] = {}


def _sp3(rel: str) -> PreciseOrbit:
    if rel not in _cache:
        _cache[rel] = parse_sp3((GNSS / rel).read_text())
    return _cache[rel]


def test_igs_header_and_node_values():
    sp3 = _sp3("rtklib/igs15904.sp3")
    assert sp3.version == "c" and sp3.time_system == "GPS" and sp3.agency == "IGS"
    assert len(sp3.epochs_gps_s) == 96 and len(sp3.sat_ids) == 32
    t0, t1 = sp3.coverage()
    assert t0 == 1590 * 604800 + 345600 and t1 - t0 == 95 * 900
    st = sp3.states(t0, ["G02"])
    np.testing.assert_allclose(
        st.pos_ecef_m[0], [-14889160.729, -5131952.946, -21416801.336], rtol=0, atol=1e-6
    )
    rel = -2 * st.pos_ecef_m[0] @ st.vel_ecef_mps[0] / C_MPS**2  # added relativistic term
    assert st.clk_bias_s[0] == pytest.approx(269.108429e-6 + rel, abs=1e-15)
    # G01's clock is 999999.999999 (missing): position valid, clock NaN
    g1 = sp3.states(t0 + 450.0, ["G01"])
    assert g1.valid[0] and np.isnan(g1.clk_bias_s[0])


def test_interpolation_leave_out_epochs():
    """Decimate the NGA 5-min table to the IGS 15-min spacing and interpolate at the dropped
    epochs: order-9 Lagrange is good to millimetres there (the truncation error grows as
    h^10: at 30 min it is already ~0.5 m, so the spacing matters)."""
    full = _sp3("gpstk/test_input_sp3_nav_2015_200.sp3")
    coarse = PreciseOrbit(
        full.epochs_gps_s[::3], full.sat_ids, full.pos_ecef_m[::3], full.clk_bias_s[::3]
    )
    errs = []
    for t in full.epochs_gps_s[1:-3:3]:
        a, b = coarse.states(t), full.states(t)
        m = a.valid & b.valid
        errs.append(np.linalg.norm(a.pos_ecef_m[m] - b.pos_ecef_m[m], axis=1))
    errs = np.concatenate(errs)
    assert np.percentile(errs, 95) < 0.01, np.percentile(errs, 95)
    assert np.max(errs) < 0.2, np.max(errs)  # table ends, where the window is one-sided


def test_velocity_matches_sp3a_velocity_records():
    """The NGA SP3-a file carries V records (dm/s): the interpolant's derivative must
    agree with them."""
    rel = "gpstk/test_input_sp3_nav_2015_200.sp3"
    sp3 = _sp3(rel)
    assert sp3.version == "a" and len(sp3.epochs_gps_s) == 288 and sp3.sat_ids[0] == "G01"
    lines = (GNSS / rel).read_text().splitlines()
    k = [i for i, ln in enumerate(lines) if ln.startswith("*")][100]
    t = sp3.epochs_gps_s[100]
    ref = {}
    for ln in lines[k + 1 : k + 63]:
        if ln.startswith("V"):
            ref[f"G{int(ln[1:4]):02d}"] = [float(ln[c : c + 14]) * 0.1 for c in (4, 18, 32)]
    st = sp3.states(t, list(ref))
    np.testing.assert_allclose(st.vel_ecef_mps, np.array(list(ref.values())), rtol=0, atol=2e-3)
    # and between nodes the derivative is that of the positions
    h = 1.0
    tm = t + 137.0
    d = (sp3.states(tm + h).pos_ecef_m - sp3.states(tm - h).pos_ecef_m) / (2 * h)
    np.testing.assert_allclose(sp3.states(tm).vel_ecef_mps, d, rtol=0, atol=1e-4)


def test_short_table_and_multi_gnss():
    sp3 = _sp3("gnss_lib_py/COD0OPSRAP_20230730000_01D_05M_ORB.SP3")
    assert len(sp3.epochs_gps_s) == 3  # header says 289: a subset, fewer nodes are used
    assert {s[0] for s in sp3.sat_ids} == {"G", "R", "E"} and len(sp3.sat_ids) == 78
    st = sp3.states(sp3.epochs_gps_s[1], ["G01", "E01", "R01"])
    assert st.valid.all()
    np.testing.assert_allclose(
        st.pos_ecef_m[0], sp3.pos_ecef_m[1, sp3.sat_ids.index("G01")], rtol=0, atol=1e-6
    )
    mid = sp3.states(sp3.epochs_gps_s[0] + 150.0)
    r = np.linalg.norm(mid.pos_ecef_m[mid.valid], axis=1)
    assert np.all((r > 25e6) & (r < 30e6))


def test_outside_coverage_and_unknown_ids():
    sp3 = _sp3("rtklib/igs15904.sp3")
    t0, t1 = sp3.coverage()
    assert not sp3.states(t0 - 1.0).valid.any()
    assert not sp3.states(t1 + 1.0).valid.any()
    st = sp3.states(t0 + 10.0, ["E01", "G05"])
    assert st.valid.tolist() == [False, True] and np.isnan(st.pos_ecef_m[0]).all()


def _minimal_sp3(records: str) -> str:
    return (
        "#dP2023  3 14  0  0  0.00000000       2 d     IGS20 FIT  TST\n"
        "## 2253 172800.00000000   300.00000000 60017 0.0000000000000\n"
        "+    1   G01  0  0  0  0  0  0  0  0  0  0  0  0  0  0  0  0\n"
        "%c G  cc GPS ccc cccc cccc cccc cccc ccccc ccccc ccccc ccccc\n" + records + "EOF\n"
    )


def test_missing_position_and_utc_time_system():
    text = _minimal_sp3(
        "*  2023  3 14  0  0  0.00000000\n"
        "PG01      0.000000      0.000000      0.000000 999999.999999\n"
        "*  2023  3 14  0  5  0.00000000\n"
        "PG01  21831.572967  14746.989380  -4963.026791    203.089254\n"
    )
    sp3 = parse_sp3(text)
    # any window that touches the gap is invalid, even at the good node (the velocity, the
    # derivative of the interpolant, needs every node)
    assert not sp3.states(sp3.epochs_gps_s[0] + 60.0).valid[0]
    assert not sp3.states(sp3.epochs_gps_s[1]).valid[0]
    assert np.isnan(sp3.pos_ecef_m[0, 0]).all() and np.isnan(sp3.clk_bias_s[0, 0])
    np.testing.assert_allclose(sp3.clk_bias_s[1, 0], 203.089254e-6)
    utc = parse_sp3(text.replace("cc GPS ccc", "cc UTC ccc"))
    assert utc.epochs_gps_s[0] - sp3.epochs_gps_s[0] == 18.0


@pytest.mark.parametrize(
    ("text", "match"),
    [("", "not an SP3"), ("hello\n", "not an SP3"), ("#dP2023\n", "no epoch"),
     (_minimal_sp3("*  2023  3 14  0  0  0.00000000\nPG01  21831.5xx967\n"), "bad SP3"),
     (_minimal_sp3("*  2023  3 xx\n"), "bad SP3 epoch")],
)  # fmt: skip
def test_bad_sp3_is_one_line_value_error(text, match):
    with pytest.raises(ValueError, match=match) as exc:
        parse_sp3(text)
    assert "\n" not in str(exc.value)
