"""``coopnav-sim generate``: writes a loadable data set; bad input is one line and exit 2."""

import subprocess
import sys

import numpy as np
import pytest

from sitl_sim.cli import main
from sitl_sim.dataset import load_npz


def test_generate_writes_a_data_set(tmp_path, capsys):
    out = tmp_path / "run.npz"
    rc = main(["generate", "--scenario", "building", "--duration", "3", "--seed", "4", "--out", str(out),
               "--set", "constellation=gnss", "--set", "imu.preset=tactical"])  # fmt: skip
    assert rc == 0
    assert "300 IMU samples" in capsys.readouterr().out
    d = load_npz(out)
    assert d.scenario.constellation == "gnss" and d.scenario.imu.name == "tactical" and d.seed == 4
    # per GNSS epoch: Truth, AttitudeReport, GnssEpoch, StandaloneFix (UAV), Truth, GnssEpoch,
    # StandaloneFix, VehicleState (UGV), UwbRange; and the UAV's mission once
    assert d["imu.t_gps_s"].shape == (300,) and len(list(d.events())) == 300 + 3 * 9 + 1


@pytest.mark.parametrize(
    "args",
    [
        ["--scenario", "nowhere", "--out", "{tmp}/a.npz"],
        ["--scenario", "{tmp}/bad.toml", "--out", "{tmp}/a.npz"],
        ["--out", "{tmp}/no/such/dir/a.npz"],
        ["--out", "{tmp}"],
        ["--duration", "-3", "--out", "{tmp}/a.npz"],
        ["--duration", "soon", "--out", "{tmp}/a.npz"],
        ["--set", "nokey", "--out", "{tmp}/a.npz"],
        ["--set", "uav.height_agl_m=high", "--out", "{tmp}/a.npz"],
        [],
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args):
    (tmp_path / "bad.toml").write_text("name = [\n")
    argv = ["generate"] + [a.format(tmp=tmp_path) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("coopnav-sim generate: error:")
    assert not (tmp_path / "a.npz").exists()


@pytest.mark.integration
def test_module_entry_point(tmp_path):
    out = tmp_path / "x.npz"
    ok = subprocess.run(
        [sys.executable, "-m", "sitl_sim", "generate", "--scenario", "open-sky", "--duration", "2", "--out", str(out)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    assert np.asarray(load_npz(out)["uwb.range_m"]).shape == (2,)
    bad = subprocess.run(
        [sys.executable, "-m", "sitl_sim", "generate", "--scenario", "nope", "--out", str(out)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
