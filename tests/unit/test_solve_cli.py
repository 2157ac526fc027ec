"""``coopnav solve``: real RINEX observations through the navigator (GNSS-only mode), against
the best station positions we can establish.

* 0759 (GEONET, RTKLIB's test data): the GEONET F3 solution in RTKLIB's stations.pos
  (35.160866522 N, 139.613842697 E, h 68.3892 m, epoch 2009.0; the data are of 2005 and
  Japan moves a few cm a year: dm-level truth).  The header's APPROX position is 2.1 m
  from it.
* ARL1 (ARL:UT, GPSTk's test data): GPSTk's test_tides reference ``ARL.2012.0000``
  (-740289.9049, -5457071.7352, 3207245.5544) m; the header's APPROX agrees to 1.9 cm.

Measured (docs/commands.md): 0759 L1 (its code pair is C1/P2, so auto takes L1) 1.09 m; ARL1
iono-free with its broadcast orbits 0.37 m, with NGA's SP3 0.87 m."""

import json
import math

import numpy as np
import pytest

from coopnav_mav.cli import main
from coopnav_mav.core import frames

from testkit import DATA_DIR

RTK = DATA_DIR / "gnss" / "rtklib"
GPSTK = DATA_DIR / "gnss" / "gpstk"
F3_0759 = frames.lla2ecef(math.radians(35.160866522), math.radians(139.613842697), 68.3892)
ARL1 = np.array([-740289.9049, -5457071.7352, 3207245.5544])


def solve(tmp_path, *args) -> dict:
    out = tmp_path / "s.json"
    assert main(["solve", *map(str, args), "--json", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize(
    ("obs", "orbits", "ref", "mode", "within_m"),
    [
        (RTK / "07590920.05o", ("--nav", RTK / "07590920.05n"), F3_0759, "L1", 1.5),
        (GPSTK / "arlm200b.15o", ("--nav", GPSTK / "arlm2000.15n"), ARL1, "iono-free", 0.6),
        (GPSTK / "arlm200b.15o", ("--sp3", GPSTK / "test_input_sp3_nav_2015_200.sp3"), ARL1,
         "iono-free", 1.2),
    ],
)  # fmt: skip
def test_real_stations_land_near_their_reference(tmp_path, obs, orbits, ref, mode, within_m):
    r = solve(tmp_path, obs, *orbits, "--ref", *ref)
    assert r["mode"] == mode and r["epochs"] == r["epochs_in_file"] == 120
    d = np.array(r["mean_ecef_m"]) - ref
    assert np.linalg.norm(d) == pytest.approx(r["mean_minus_ref_3d_m"], abs=1e-6)
    assert r["mean_minus_ref_3d_m"] < within_m
    lat, lon, h = r["mean_lla"]
    np.testing.assert_allclose(
        frames.lla2ecef(math.radians(lat), math.radians(lon), h), r["mean_ecef_m"], rtol=0,
        atol=1e-3,
    )  # fmt: skip
    assert len(r["solutions"]) == 120 and all(len(s["sigma_enu_m"]) == 3 for s in r["solutions"])
    assert max(r["std_enu_m"]) < 2.0
    assert r["counters"]["code_used"] > 120 * 5


def test_plot_is_written(tmp_path):
    png = tmp_path / "s.png"
    rc = main(["solve", str(GPSTK / "arlm200b.15o"), "--nav", str(GPSTK / "arlm2000.15n"),
               "--plot", str(png)])  # fmt: skip
    assert rc == 0 and png.stat().st_size > 10_000


@pytest.mark.parametrize(
    "args",
    [
        ["solve", "missing.05o", "--nav", str(RTK / "07590920.05n")],
        ["solve", str(RTK / "07590920.05o"), "--nav", "missing.05n"],
        ["solve", str(RTK / "07590920.05o")],  # no orbits
        ["solve", str(RTK / "07590920.05n"), "--nav", str(RTK / "07590920.05n")],  # nav as obs
        ["solve", str(RTK / "07590920.05o"), "--nav", str(RTK / "07590920.05n"), "--el-mask", "95"],
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, capsys):
    with pytest.raises(SystemExit) if len(args) == 2 else _no_raise():
        rc = main(args)
        assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err and "Traceback" not in err


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
