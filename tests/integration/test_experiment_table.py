"""``coopnav experiment table``: the JSON's keys on a tiny run, the figures, the
same world seed through every strategy, the vectorised twin of a parked run, the Dask path
on a LocalCluster, ``all`` and the one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopnav_mav import cli
from coopnav_tools import table
from coopnav_tools.table_plots import PLANNED

pytestmark = pytest.mark.integration

STRATEGY_KEYS = {
    "ugv_role", "rms_e_m", "rms_n_m", "rms_v_m", "rms_3d_m", "median_3d_m", "uwb_used",
    "runs", "anees", "anees_band", "anees_in_band", "anees_inside", "tail_low", "tail_high",
    "nees_ratio_median", "nees_ratio_in_range",
    "pdop_gnss_median", "pdop_aug_median", "per_run", "rms_3d_ugv_m",
    "keepout_radius_m", "keepout_violation_s", "keepout_runs_violated", "ugv_min_distance_m",
}  # fmt: skip


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """2 runs x 30 s x the five strategies through the command line, two processes."""
    d = tmp_path_factory.mktemp("table")
    argv = ["experiment", "table", "--runs", "2", "--duration", "30", "--seed", "4",
            "--workers", "2", "--json", str(d / "t.json"), "--plots", str(d / "plots"),
            "--no-progress"]  # fmt: skip
    assert cli.main(argv) == 0
    return json.loads((d / "t.json").read_text()), d / "plots"


def test_json_has_exactly_the_issues_keys(tiny):
    res, _ = tiny
    assert set(res) == {"constellation", "scenario", "runs", "duration_s", "strategies",
                        "filter_model", "filter", "range_fused", "frequencies", "comparisons",
                        "paper"}  # fmt: skip
    assert (res["filter"], res["range_fused"], res["frequencies"]) == ("single", True, None)
    assert (res["constellation"], res["scenario"], res["runs"], res["duration_s"]) == (
        "gps", "building", 2, 30.0,
    )  # fmt: skip
    assert list(res["strategies"]) == list(table.STRATEGIES)
    for name, s in res["strategies"].items():
        assert set(s) == STRATEGY_KEYS, name
        assert [p["seed"] for p in s["per_run"]] == [4, 5]
        assert s["rms_3d_m"] > 0 and 0.0 <= s["anees_in_band"] <= 1.0 and s["runs"] == 2
        assert s["anees_band"][0] < 3.0 < s["anees_band"][1]
        for p in s["per_run"]:
            assert {"nees_mean", "nees_ratio", "tail_low", "tail_high", "keepout_radius_m",
                    "keepout_violation_s", "ugv_min_distance_m"} <= set(p)  # fmt: skip
        # the table's RMS is the mean of the runs' RMS (the paper's "average RMS")
        per = [p["rms_3d_m"] for p in s["per_run"] if p["rms_3d_m"] is not None]
        assert s["rms_3d_m"] == pytest.approx(np.mean(per), abs=1e-12)


def test_every_strategy_flies_the_same_worlds(tiny):
    res, _ = tiny
    s = res["strategies"]
    for i in range(2):
        runs = [s[name]["per_run"][i] for name in s]
        assert len({(p["lat_deg"], p["lon_deg"], p["t_start_gps_s"]) for p in runs}) == 1
        assert len({p["epochs_compared"] for p in runs}) == 1  # common epochs
    none, parked = s["absent"], s["parked"]
    assert [s[n]["ugv_role"] for n in s] == ["absent", "parked", "planned", "planned", "planned"]
    assert none["uwb_used"] == 0 and none["pdop_aug_median"] == none["pdop_gnss_median"]
    assert all(p["ugv_path_m"] is None for p in none["per_run"])
    assert parked["uwb_used"] > 0 and all(p["ugv_path_m"] < 1.0 for p in parked["per_run"])
    # the UGV's own error: its report against its truth, metres in the building
    assert all(0.0 < p["rms_3d_ugv_m"] < 20.0 for p in parked["per_run"])
    assert all(p["rms_3d_ugv_m"] is None for p in none["per_run"])  # no UGV, no report
    for name in PLANNED:  # a planned UGV drives, unless the keep-out holds it (where the
        # UAV may be surrounds the UGV: every step nears some of it)
        for p in s[name]["per_run"]:
            held = p["keepout_steps"].get("holding", 0)
            assert p["ugv_path_m"] > 10.0 or held >= 10, (name, p["seed"], held)
            assert p["keepout_violation_s"] == 0.0, (name, p["seed"])


def test_figures_are_written(tiny):
    _, plots = tiny
    for name in table.PLOT_FILES:
        f = plots / name
        assert f.is_file() and f.stat().st_size > 10_000, name
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_vectorised_twin_of_a_parked_run_gives_the_same_numbers():
    """``parked`` flies ``sitl_sim.world.generate``'s events; through the stepped world
    (the path of the moving strategies) every epoch's error is the same."""
    job = table.Job("building", "gps", 6, 20.0, "parked")
    a = table.fly(job)
    b = table.fly(table.Job("building", "gps", 6, 20.0, "parked", world=True))
    np.testing.assert_array_equal(a["seq"], b["seq"])
    np.testing.assert_allclose(a["err_enu_m"], b["err_enu_m"], rtol=0, atol=1e-9)
    assert a["uwb_used"] == b["uwb_used"] > 0


def test_the_differential_row_reports_its_fixes_and_the_range_can_be_left_out():
    """``--filter differential``: each solution's fix state and baseline error per run, the
    fix figures pooled; ``--no-range`` fuses no range (the same world otherwise)."""
    cfg = table.TableConfig("gps", "building", 1, 6, 20.0, ("parked",), filter="differential")
    with_range, results = table.run_table(cfg, workers=1)
    r = results[0]
    assert set(np.unique(r["fix_state"])) <= {"single", "float", "fixed"}
    assert np.any(r["fix_state"] != "single")  # the UGV's raw GNSS is used
    diff = r["fix_state"] != "single"
    assert np.all(np.isfinite(r["baseline_err_m"][diff]))
    row = with_range["strategies"]["parked"]
    assert {"fix_rate", "wrong_fix_share", "fixed_epochs", "wrong_fixes"} <= set(row)
    assert row["uwb_used"] > 0
    cfg = table.TableConfig("gps", "building", 1, 6, 20.0, ("parked",), filter="differential",
                            use_range=False)  # fmt: skip
    without, _ = table.run_table(cfg, workers=1)
    assert without["range_fused"] is False and without["strategies"]["parked"]["uwb_used"] == 0


@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_numbers():
    distributed = pytest.importorskip("distributed")
    cfg = table.TableConfig("gps", "building", 1, 8, 20.0, ("absent", "greedy"))
    local, _ = table.run_table(cfg, workers=1)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        with distributed.Client(cluster) as client:
            remote, results = table.run_table(cfg, dask=client)
    assert remote == local
    assert {r["strategy"] for r in results} == {"absent", "greedy"}


def test_all_writes_its_results(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["experiment", "all", "--out", str(out), "--only", "fig2,uwb-indoor",
            "--fig2-runs", "20", "--no-progress"]  # fmt: skip
    assert cli.main(argv) == 0
    for f in ("results/fig2_pdop_reduction.json", "results/uwb_indoor.json",
              "results/all.json", "img/fig2_pdop_reduction.png", "img/uwb_indoor.png"):  # fmt: skip
        assert (out / f).is_file(), f
    timing = json.loads((out / "results" / "all.json").read_text())
    assert set(timing["steps"]) == {"fig2", "uwb-indoor"}
    page = (out / "results.md").read_text()  # the page, from the JSON just written
    assert "## One ranging source's PDOP cut" in page and "## Real indoor UWB data" in page
    assert "The UGV strategies" not in page  # no table was run


@pytest.mark.parametrize(
    "flags",
    [
        ["table", "--strategies", "none,fast"],
        ["table", "--runs", "0"],
        ["table", "--duration", "5"],
        ["table", "--constellation", "glonass"],
        ["table", "--workers", "3", "--dask", "tcp://127.0.0.1:1"],
        ["table", "--dask", "tcp://127.0.0.1:1"],
        ["all"],
        ["all", "--out", "/nonexistent/dir/x"],
        ["all", "--out", "OUT", "--only", "uwb-indoor", "--data", "/nonexistent"],
    ],
)
def test_bad_flags_give_one_line_and_exit_2(flags, capsys, tmp_path):
    flags = [str(tmp_path / "o") if f == "OUT" else f for f in flags]
    try:
        code = cli.main(["experiment", *flags])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0], err


def test_regional_drives_toward_its_target_in_closed_loop():
    """Eq. 19-20 as printed step away from the grid's best point; ours toward it: over 20
    epochs the UGV's reported position closes on the planner's target (seed 0 starts the UGV
    ~110 m out, clear of the ~80 m keep-out radius in force). It drives at 1 m/s, its route
    bending round the building in its way, so the straight-line distance closes by about
    0.7 m an epoch: the sign is the test (Eq. 19-20 as printed would open it). The
    filter is given the scenario's models: this is a test of the planner's step, and with
    mismatched models the filter's first solutions hold the UGV still for two epochs."""
    job = table.Job("building", "gps", 0, 21.0, "regional", record=True, filter_model="matched")
    r = table.fly(job)["record"]
    ok = np.isfinite(r.planner_target_enu_m).all(axis=1) & np.isfinite(r.ugv_pos_enu_m).all(axis=1)
    d = np.hypot(*(r.planner_target_enu_m[ok, :2] - r.ugv_pos_enu_m[ok, :2]).T)
    assert ok.sum() >= 15
    assert d[-1] < d[0] - 0.5 * (ok.sum() - 1)


def test_the_companion_gives_the_planner_the_filters_terms(monkeypatch):
    """``feasible`` plans on the filter's P, the anchor's reported accuracy and the lines of
    sight of the ranges fused so far (one per 2 m of the UGV's travel)."""
    import coopnav_mav.core.planning as planning

    seen = []
    real = planning.plan_steps

    def spy(*args, **kw):
        seen.append(kw)
        return real(*args, **kw)

    monkeypatch.setattr(planning, "plan_steps", spy)
    # seed 5: the UGV drives from the start (a UGV that first backs out of the keep-out
    # travels less to space the lines of sight by)
    table.fly(table.Job("building", "gps", 5, 15.0, "feasible"))
    assert len(seen) >= 10
    last = seen[-1]
    assert last["P_pos_enu_m2"].shape == (3, 3)
    (A,) = last["anchor_covs"]
    assert A.shape == (3, 3) and 0.0 < A[0, 0] == A[1, 1] < 100.0 and A[2, 2] > 0.0
    hist = np.atleast_2d(last["prev_anchors"][0])
    assert 2 <= len(hist) <= 10  # ~14 m of travel at 1 m per epoch, one point per 2 m
    assert np.all(np.linalg.norm(np.diff(hist, axis=0), axis=1) >= 2.0)
    assert last["prev_targets"][0] is not None


def test_a_ugv_starting_inside_the_inflated_zone_steps_out_and_the_truth_stays_clear():
    """Seed 12 (the building, the demo's scenario): the UGV starts inside the keep-out the
    estimate's uncertainty inflates (a three-satellite sky), the range proving the UAV
    farther.  It backs away until the discs and the range together prove it clear, then
    drives -- where on the range's proof alone it was held almost the whole run -- and its
    true distance to the UAV never falls below the radius."""
    r = table.fly(table.Job("building", "gps", 12, 30.0, "feasible"))
    p = table.run_summary(r, r["seq"])
    steps = p["keepout_steps"]
    assert steps.get("backing away", 0) >= 3, steps
    assert steps.get("holding", 0) <= 5, steps
    assert p["ugv_path_m"] > 15.0
    assert p["keepout_violation_s"] == 0.0
    assert p["ugv_min_distance_m"] > p["keepout_radius_m"]


@pytest.mark.parametrize("filt", ["single", "differential"])
def test_the_keep_out_has_the_ranges_the_filter_fused(filt, monkeypatch):
    """The range's floor joins the keep-out on every epoch whose range the filter took,
    whichever filter: the differential one fuses the instant's ranges when it closes."""
    import coopnav_mav.core.planning as planning

    epochs = []
    real = planning.range_floor_m

    def spy(*args, **kw):
        epochs.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(planning, "range_floor_m", spy)
    r = table.fly(table.Job("building", "gps", 12, 12.0, "feasible", filter=filt))
    assert r["uwb_used"] >= 10
    # two zones an epoch (reaction, sweep), one range each
    assert len(epochs) >= 2 * (r["uwb_used"] - 1), (len(epochs), r["uwb_used"])
