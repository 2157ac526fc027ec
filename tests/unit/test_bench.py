"""The benchmark harness runs named cases and writes the documented JSON (no timing asserts)."""

import json

from coopnav_tools import bench


def test_cases_are_discovered():
    cases, _ = bench.discover()
    for name in ("pdop_grid_2601", "pdop_grid_40401", "pdop_grid_2601_naive"):
        assert name in cases
    for name in ("pipeline_udp_600s", "pipeline_udp_600s_dashboard", "pipeline_udp_600s_null",
                 "epoch_to_waypoint_latency", "companion_rss_1h"):  # fmt: skip
        assert name in cases  # the companion app's (tools/benchcases/app.py)


def test_bench_writes_json(tmp_path, capsys):
    out = tmp_path / "b.json"
    code = bench.main(
        [
            "--case",
            "pdop_grid_2601",
            "--case",
            "pdop_grid_2601_naive",
            "--repeats",
            "2",
            "--json",
            str(out),
        ]
    )
    assert code == 0
    d = json.loads(out.read_text())
    assert set(d) == {"machine", "cases"}
    assert d["machine"]["cpu_count"] >= 1
    for name in ("pdop_grid_2601", "pdop_grid_2601_naive"):
        c = d["cases"][name]
        assert set(c) == {"median_s", "min_s", "max_s", "n"}
        assert 0 < c["min_s"] <= c["median_s"] <= c["max_s"] and c["n"] >= 2


def test_unknown_case_is_an_error(capsys):
    assert bench.main(["--case", "no_such_case"]) == 2
    assert "unknown case" in capsys.readouterr().err


def test_cases_that_measure_more_than_time_report_it():
    values = iter(range(100))
    res = bench.time_case(
        lambda: {"p99_ms": float(next(values)), "label": "x"}, repeats=3, min_time_s=0
    )
    extra = res["extra"]
    assert [e["p99_ms"] for e in extra["repeats"]] == [2.0, 3.0, 4.0]  # two warm-up calls first
    assert extra["median"] == {"p99_ms": 3.0}  # non-numeric keys are kept per repeat only
    assert "extra" not in bench.time_case(lambda: None, repeats=2, min_time_s=0)
