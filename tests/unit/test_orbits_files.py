"""File loaders around the orbit parsers: errors name the path, gzip is transparent."""

from __future__ import annotations

import datetime as dt
import gzip

import numpy as np
import pytest

from coopnav_mav import gnss_files
from coopnav_mav.core.gnss_time import gps_s_from_datetime
from coopnav_mav.core.orbits import (
    AlmanacOrbit,
    BroadcastEphemeris,
    NominalConstellation,
    PreciseOrbit,
)

from testkit import DATA_DIR

NAV = DATA_DIR / "gnss" / "gnss_lib_py" / "brdc1190.21n"
SP3 = DATA_DIR / "gnss" / "gnss_lib_py" / "COD0OPSRAP_20230730000_01D_05M_ORB.SP3"
YUMA = DATA_DIR / "almanac" / "test_input_yuma377.txt"
SEM = DATA_DIR / "almanac" / "test_input_sem387.txt"


def test_loaders_and_autodetect():
    assert isinstance(gnss_files.load_nav(NAV), BroadcastEphemeris)
    assert isinstance(gnss_files.load_sp3(SP3), PreciseOrbit)
    hint = gps_s_from_datetime(dt.datetime(2007, 1, 1))
    assert gnss_files.load_almanac(YUMA, hint).fmt == "yuma"
    assert gnss_files.load_almanac(SEM, hint).week == 1411
    assert isinstance(gnss_files.load_orbit_source(str(NAV)), BroadcastEphemeris)
    assert isinstance(gnss_files.load_orbit_source(SP3), PreciseOrbit)
    assert isinstance(gnss_files.load_orbit_source(SEM, hint), AlmanacOrbit)
    src = gnss_files.load_orbit_source("gnss")
    assert isinstance(src, NominalConstellation) and len(src.sat_ids) == 96


def test_gzip_is_transparent(tmp_path):
    gz = tmp_path / "brdc1190.21n.gz"
    gz.write_bytes(gzip.compress(NAV.read_bytes()))
    a, b = gnss_files.load_nav(gz), gnss_files.load_nav(NAV)
    t = 0.5 * sum(b.coverage())
    np.testing.assert_array_equal(a.states(t).pos_ecef_m, b.states(t).pos_ecef_m)


def test_errors_name_the_path(tmp_path):
    empty = tmp_path / "empty.nav"
    empty.write_text("")
    junk = tmp_path / "junk.sp3"
    junk.write_text("this is not an orbit file\n")
    binary = tmp_path / "x.bin"
    binary.write_bytes(b"\x00\x01\x02" * 100)
    compressed = tmp_path / "x.Z"
    compressed.write_bytes(b"\x1f\x9d\x90abc")
    cases = [
        (gnss_files.load_nav, empty, "not a RINEX"),
        (gnss_files.load_nav, junk, "not a RINEX"),
        (gnss_files.load_sp3, junk, "not an SP3"),
        (gnss_files.load_almanac, junk, "neither a YUMA nor a SEM"),
        (gnss_files.load_nav, binary, "binary"),
        (gnss_files.load_nav, compressed, "decompress"),
        (gnss_files.load_orbit_source, junk, "not a RINEX navigation, SP3"),
    ]
    for fn, path, match in cases:
        with pytest.raises(ValueError, match=match) as exc:
            fn(path)
        msg = str(exc.value)
        assert msg.startswith(f"{path}: ") and "\n" not in msg


def test_missing_file_passes_through(tmp_path):
    for fn in (gnss_files.load_nav, gnss_files.load_sp3, gnss_files.load_almanac):
        with pytest.raises(FileNotFoundError):
            fn(tmp_path / "nope.txt")
    with pytest.raises(FileNotFoundError):
        gnss_files.load_orbit_source(str(tmp_path / "nope.rnx"))
