"""The paper's Fig. 2 experiment (section 2.2): statistics, JSON, plot and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopnav_mav import cli
from coopnav_mav.core import dop, frames
from coopnav_tools import experiment
from coopnav_tools.experiment import pdop_reduction_sample, run_pdop_reduction


@pytest.fixture(scope="module")
def fig2_200() -> dict:
    return run_pdop_reduction(200, "building", 25.0, 1.0, 30.0, seed=2024, progress=False)


def test_poor_geometry_gains_most(fig2_200):
    """Paper: up to ~90 % at PDOP 10; here a median of >= 75 % where PDOP >= 8, and more
    than where PDOP < 3."""
    s = fig2_200["samples"]
    p = np.array([x["pdop_gnss"] for x in s])
    mx = np.array([x["max_reduction_pct"] for x in s])
    poor, good = p >= 8.0, p < 3.0
    assert poor.sum() >= 10 and good.sum() >= 10
    assert np.median(mx[poor]) >= 75.0
    assert np.median(mx[poor]) > np.median(mx[good])


def test_samples_and_bins_are_consistent(fig2_200):
    r = fig2_200
    assert r["runs"] == 200 and r["runs"] == len(r["samples"]) + r["skipped"]
    assert 0 < r["skipped"] < 100  # a few draws see fewer than four satellites
    for x in r["samples"]:
        assert x["pdop_gnss"] >= 1.0
        assert 0.0 <= x["min_reduction_pct"] <= x["max_reduction_pct"] < 100.0
    assert sum(b["n"] for b in r["binned"]) == len(r["samples"])
    for b in r["binned"]:
        inside = [
            x
            for x in r["samples"]
            if x["pdop_gnss"] >= b["pdop_lo"]
            and (b["pdop_hi"] is None or x["pdop_gnss"] < b["pdop_hi"])
        ]
        assert len(inside) == b["n"]
        assert b["max_reduction_pct_median"] == pytest.approx(
            np.median([x["max_reduction_pct"] for x in inside])
        )
    assert r["binned"][-1]["pdop_hi"] is None or r["binned"][-1]["pdop_hi"] <= 30.0


def test_reduction_is_the_papers_percentage_on_a_constructed_sky():
    az = np.radians([0.0, 90.0, 180.0, 270.0, 45.0])
    el = np.radians([60.0, 60.0, 60.0, 60.0, 85.0])
    G = dop.geometry_matrix(frames.enu_from_azel(az, el))
    grid = np.array([[20.0, 0.0, -30.0], [0.0, 1.0, -30.0]])
    pdop, best, worst = pdop_reduction_sample(G, grid)
    base = np.sqrt(np.trace(np.linalg.inv(G.T @ G)[:3, :3]))
    aug = []
    for g in grid:
        u = -g / np.linalg.norm(g)
        Ga = np.vstack((G, np.r_[u, 0.0]))
        aug.append(np.sqrt(np.trace(np.linalg.inv(Ga.T @ Ga)[:3, :3])))
    assert pdop == pytest.approx(base)
    assert best == pytest.approx(100 * (base - min(aug)) / base)
    assert worst == pytest.approx(100 * (base - max(aug)) / base)
    assert pdop_reduction_sample(G[:3], grid) is None  # degenerate: skipped


def test_seeded_runs_repeat_and_masks_differ():
    a = run_pdop_reduction(15, seed=5, progress=False)
    b = run_pdop_reduction(15, seed=5, progress=False)
    assert a == b
    sky = run_pdop_reduction(15, mask="open-sky", seed=5, progress=False)
    assert np.median([x["pdop_gnss"] for x in sky["samples"]]) < np.median(
        [x["pdop_gnss"] for x in a["samples"]]
    )
    canyon = run_pdop_reduction(5, mask="urban-canyon", seed=5, progress=False)
    assert canyon["runs"] == 5


def test_progress_bar_runs(capsys):
    r = run_pdop_reduction(3, seed=1, progress=True)
    assert r["runs"] == 3
    assert "pdop-reduction" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------
# command line: `coopnav experiment ...` through the application's own entry point, which
# imports the tool only when the subcommand is invoked


def _cli(argv: list[str]) -> int:
    return cli.main(argv)


def test_command_writes_json_and_plot(tmp_path, capsys):
    js, png = tmp_path / "fig2.json", tmp_path / "fig2.png"
    rc = _cli(
        ["experiment", "pdop-reduction", "--runs", "40", "--seed", "3", "--grid", "20",
         "--step", "2", "--uav-height", "25", "--json", str(js), "--plot", str(png),
         "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    d = json.loads(js.read_text())
    assert set(d) >= {"runs", "samples", "binned", "skipped"}
    assert d["runs"] == 40 and d["config"]["grid_m"] == 20.0 and d["config"]["uav_height_m"] == 25
    assert set(d["samples"][0]) == {"pdop_gnss", "max_reduction_pct", "min_reduction_pct"}
    assert set(d["binned"][0]) == {
        "pdop_lo",
        "pdop_hi",
        "max_reduction_pct_median",
        "min_reduction_pct_median",
        "n",
    }
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "median max" in capsys.readouterr().out


@pytest.mark.parametrize(
    "flags",
    [
        ["--runs", "0"],
        ["--runs", "many"],
        ["--mask", "forest"],
        ["--grid", "-5"],
        ["--step", "nan"],
        ["--uav-height", "0"],
        ["--seed", "x"],
        ["--bogus"],
        ["--grid", "2", "--step", "5"],
        ["--json", "/nonexistent-dir/x.json"],
        ["--plot", "/nonexistent-dir/x.png"],
    ],
)
def test_bad_flags_give_one_line_and_exit_2(flags, capsys):
    argv = ["experiment", "pdop-reduction", "--runs", "2", "--no-progress", *flags]
    try:
        rc = _cli(argv)
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_missing_experiment_name_is_an_error(capsys):
    assert _cli(["experiment"]) == 2
    assert "pdop-reduction" in capsys.readouterr().err


def test_help_lists_the_tool_and_the_tool_has_its_own_help(capsys):
    for argv in (["--help"], ["experiment", "pdop-reduction", "--help"]):
        with pytest.raises(SystemExit) as exc:
            cli.main(argv)
        assert exc.value.code == 0
    top, tool = capsys.readouterr().out.split("usage: coopnav experiment pdop-reduction")
    assert "experiment" in top and "--runs" in tool


def test_module_entry_point_is_the_same_command(capsys):
    """``python -m coopnav_tools.experiment NAME ...`` equals ``coopnav experiment NAME ...``."""
    with pytest.raises(SystemExit) as exc:
        experiment.main(["pdop-reduction", "--runs", "0"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.startswith("coopnav experiment pdop-reduction: error:")
