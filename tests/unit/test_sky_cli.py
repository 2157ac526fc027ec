import json
import subprocess
import sys

import numpy as np
import pytest

from coopnav_mav.cli import main

from testkit import DATA_DIR

GSDC_NAV = DATA_DIR / "gnss" / "gnss_lib_py" / "brdc1190.21n"


def _run(capsys, *argv):
    code = main(["sky", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_default_is_the_building_case(capsys, tmp_path):
    js = tmp_path / "sky.json"
    code, out, err = _run(capsys, "--ugv-grid", "25", "1", "--json", str(js))
    assert code == 0, err
    assert "PDOP" in out and "mask building" in out
    d = json.loads(js.read_text())
    assert set(d) >= {"time", "sats", "dop", "ugv"}
    assert d["sats"] and all(set(s) >= {"id", "az_deg", "el_deg", "ecef_m"} for s in d["sats"])
    # a ranging source on the grid can only help, and the best helps most
    assert d["ugv"]["best_pdop"] <= d["ugv"]["worst_pdop"] <= d["dop"]["pdop"]
    assert len(d["ugv"]["best_enu_m"]) == 3 and d["ugv"]["best_enu_m"][2] == -30.0
    # building mask: nothing below 50 deg on the wall side (north, az 270..90)
    for s in d["sats"]:
        if s["az_deg"] > 270 or s["az_deg"] < 90:
            assert s["el_deg"] > 50


def test_multi_gnss_has_more_satellites_and_lower_pdop(capsys, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert _run(capsys, "--mask", "open-sky", "--json", str(a))[0] == 0
    args = ("--mask", "open-sky", "--constellation", "gps,galileo,glonass,beidou")
    assert _run(capsys, *args, "--json", str(b))[0] == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert len(db["sats"]) > 2 * len(da["sats"])
    assert db["dop"]["pdop"] < da["dop"]["pdop"]
    assert {s["id"][0] for s in db["sats"]} == {"G", "E", "R", "C"}


def test_real_broadcast_file_matches_google_azel(capsys, tmp_path):
    js = tmp_path / "g.json"
    code, out, err = _run(
        capsys, "--nav", str(GSDC_NAV), "--ecef", "-2696236.766", "-4297680.734",
        "3852385.341", "--time", "2021-04-29T22:35:25.999", "--mask-el", "0",
        "--json", str(js),
    )  # fmt: skip
    assert code == 0, err
    sats = {s["id"]: s for s in json.loads(js.read_text())["sats"]}
    google = {"G02": (43.773, 62.449), "G05": (152.994, 27.170), "G12": (112.819, 85.354)}
    for sid, (az, el) in google.items():
        assert sats[sid]["az_deg"] == pytest.approx(az, abs=0.1)
        assert sats[sid]["el_deg"] == pytest.approx(el, abs=0.1)


def test_almanac_week_rollover_resolved_against_the_requested_time(capsys, tmp_path):
    """YUMA week 377 is 10-bit: near 2007-01 it must mean GPS week 1401, not 1987's 377."""
    js = tmp_path / "a.json"
    alm = DATA_DIR / "almanac" / "test_input_yuma377.txt"
    code, out, err = _run(
        capsys, "--almanac", str(alm), "--time", "2006-11-13T12:00:00", "--json", str(js)
    )
    assert code == 0, err
    sats = json.loads(js.read_text())["sats"]
    assert sats and all(2.5e7 < np.linalg.norm(s["ecef_m"]) < 2.7e7 for s in sats)


def test_sats_filter_and_plot(capsys, tmp_path):
    js, png = tmp_path / "s.json", tmp_path / "s.png"
    code, out, err = _run(
        capsys, "--mask", "open-sky", "--json", str(js), "--plot", str(png), "--ugv-grid", "20", "2"
    )
    assert code == 0, err
    ids = [s["id"] for s in json.loads(js.read_text())["sats"]][:4]
    code, *_ = _run(capsys, "--mask", "open-sky", "--sats", ",".join(ids), "--json", str(js))
    assert code == 0
    assert sorted(s["id"] for s in json.loads(js.read_text())["sats"]) == sorted(ids)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--constellation", "gps,compass"], "unknown constellation"),
        (["--nav", "/nonexistent/brdc.21n"], "/nonexistent/brdc.21n"),
        (["--nav", str(GSDC_NAV), "--time", "2030-01-01T00:00:00"], "outside"),
        (["--time", "tomorrow"], "ISO 8601"),
        (["--sats", "G99"], "G99"),
        (["--mask-el", "89.9"], "no satellite in view"),
        (["--lla", "95", "0", "0"], "latitude"),
        (["--ugv-grid", "10", "0"], "--ugv-grid"),
        (["--mask", "forest"], "invalid choice"),
        (["--bogus"], "unrecognized"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["sky", *argv]))
    _, err = capsys.readouterr()
    assert exc.value.code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert needle in lines[0]
    assert "Traceback" not in err


def test_garbage_nav_file(capsys, tmp_path):
    bad = tmp_path / "junk.nav"
    bad.write_bytes(np.random.default_rng(1).bytes(500))
    code, _, err = _run(capsys, "--nav", str(bad))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "junk.nav" in err


@pytest.mark.integration
def test_console_entry_point_runs_as_a_process():
    r = subprocess.run(
        [sys.executable, "-m", "coopnav_mav", "sky", "--mask-el", "10"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "PDOP" in r.stdout
