"""``coopnav replay``: flags, the replay of our own tlog into a report and JSON, the
companion hook's seam, pacing and the byte progress bar."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopnav_mav.cliutil import OneLineParser
from coopnav_mav.core.runrecord import SUMMARY_KEYS
from coopnav_mav.core.types import NavSolution, PlannerStatus
from coopnav_tools import replay
from coopnav_tools.logread import TlogReader
from coopnav_tools.progress import Pacer, paced, parse_speed, progress, track_bytes

from replaykit import KEEPOUT_M, OFFSET_ENU_M, PDOP_AUG, PDOP_GNSS, write_world_tlog
from testkit import DATA_DIR

SITL = DATA_DIR / "mavlink" / "uavlogviewer_vtol_sitl.tlog"


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    path = tmp_path_factory.mktemp("own") / "flight.tlog"
    write_world_tlog(path, seconds=20.0, announce=True)  # as the simulator's own log: named
    return path


def _cli(argv, capsys):
    rc = replay.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_own_log_replays_into_report_and_json(own, tmp_path, capsys):
    rc, out, err = _cli([own, "--report", tmp_path / "rep", "--json", tmp_path / "r.json"], capsys)
    assert rc == 0 and err == "", err
    assert (
        "the companion can run on this log" in out
        and "replayed run: 20 of 20 epochs with a solution" in out
    )
    j = json.loads((tmp_path / "r.json").read_text())
    (e,) = j["logs"]
    assert e["mode"] == "replayed" and e["summary"]["companion_ready"] and e["notes"] == []
    run = e["run"]
    assert tuple(run) == SUMMARY_KEYS
    assert run["strategy"] == "greedy"  # the log's own planner's, by default
    assert run["uwb_used"] == 20 and run["rms_3d_m"] is not None  # the log's truth
    assert run["messages_in"] + run["messages_out"] == e["summary"]["messages_total"]
    assert run["messages_out"] == 20 * 3  # what the live run sent: never an input
    on_disk = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert on_disk == run
    assert {p.rsplit("/", 1)[-1] for p in e["report"]} == {
        "error_enu.png", "pdop.png", "ugv_path.png", "sky.png", "uwb.png", "summary.json",
    }  # fmt: skip


def test_several_logs_get_a_report_directory_each(own, tmp_path, capsys):
    other = tmp_path / "second.tlog"
    other.write_bytes(own.read_bytes()[: own.stat().st_size // 2])  # cut mid-run
    rc, out, _ = _cli([own, other, SITL, "--report", tmp_path / "rep"], capsys)
    assert rc == 0
    assert (tmp_path / "rep" / "flight" / "pdop.png").is_file()
    assert (tmp_path / "rep" / "second" / "pdop.png").is_file()
    assert not (tmp_path / "rep" / "uavlogviewer_vtol_sitl").exists()  # nothing to replay
    assert "torn last record" in out


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        ([], "the following arguments are required: LOG"),
        (["x.tlog", "--speed", "0"], "--speed"),
        (["x.tlog", "--speed", "fast"], "--speed"),
        (["x.tlog", "--speed", "nan"], "--speed"),
        (["x.tlog", "--strategy", "best"], "--strategy"),
        (["x.tlog", "--frobnicate"], "unrecognized arguments"),
    ],
)
def test_bad_flags_are_one_line_and_exit_2(argv, says, capsys):
    with pytest.raises(SystemExit) as exc:
        replay.main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and says in err and err.count("\n") == 1
    assert err.startswith("coopnav replay: error: ")


def test_unwritable_outputs_fail_before_reading(own, tmp_path, capsys):
    rc, out, err = _cli([own, "--json", tmp_path / "no" / "r.json"], capsys)
    assert rc == 2 and out == "" and "no such directory" in err
    (tmp_path / "f").write_text("x")
    rc, out, err = _cli([own, "--report", tmp_path / "f"], capsys)
    assert rc == 2 and "not a directory" in err


def test_registers_under_a_one_line_parser(own, capsys):
    ap = OneLineParser(prog="coopnav")
    replay.register(ap.add_subparsers(dest="command", parser_class=OneLineParser))
    args = ap.parse_args(["replay", str(SITL), "--speed", "max"])
    assert args.speed is None and args.func(args) == 0
    assert "GPS_RAW_INT" in capsys.readouterr().out


# ----------------------------------------------------------------- the companion's input


def test_the_companion_makes_its_own_solutions_not_the_recorded_ones(own):
    """The log's recorded solutions sit at truth + OFFSET_ENU_M exactly; the replayed
    ones are the filter's, one per epoch, and the recorded outputs never reach it."""
    res = replay.run_companion(TlogReader(own), keep_outputs=True)
    assert res.mode == "replayed" and res.recorded_strategy == "greedy"
    sols = [o for o in res.outputs if isinstance(o, NavSolution)]
    assert len(sols) == 20 == res.record.n_epochs
    err = res.record.error_enu_m
    assert np.all(np.isfinite(err))
    assert np.abs(err - OFFSET_ENU_M).max() > 1.0  # not the recorded offset
    assert not np.any(res.record.pdop_gnss == PDOP_GNSS)  # nor the recorded PDOP
    # run_companion's own default is the app's (feasible); the CLI passes the log's
    assert res.counters.strategy == "feasible" and res.counters.messages_out == 60
    assert res.counters.rejected == {}


def test_the_strategy_and_config_reach_the_companion(own, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[planner]\nstrategy = "regional"\nkeepout_radius_m = 55.0\n')
    from coopnav_mav.app.config import companion_config

    res = replay.run_companion(TlogReader(own), config=companion_config(cfg), keep_outputs=True)
    st = [o for o in res.outputs if isinstance(o, PlannerStatus)]
    assert {s.strategy for s in st} == {"regional"} and res.counters.strategy == "regional"
    assert min(s.keepout_radius_m for s in st) >= 55.0
    parked = companion_config(cfg, ugv_role="parked")
    res = replay.run_companion(TlogReader(own), config=parked)
    assert res.counters.strategy == "none" and res.counters.waypoints_sent == 0


def test_a_bad_config_file_is_one_line_exit_2(own, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[planner]\nstrategy = 3\n")
    rc, _out, err = _cli([own, "--config", bad], capsys)
    assert rc == 2 and err.startswith("coopnav replay: error: ") and err.count("\n") == 1
    rc, _out, err = _cli([own, "--config", tmp_path / "missing.toml"], capsys)
    assert rc == 2 and err.count("\n") == 1


def test_the_companions_own_frames_are_the_apps_component():
    from coopnav_mav.link.messages import COMPANION_COMPID

    assert replay.COMPANION_COMPID == COMPANION_COMPID


def test_recorded_mode_reads_the_live_runs_outputs(own):
    res = replay.recorded_run(TlogReader(own))
    assert res.mode == "recorded" and res.record.n_epochs == 20
    np.testing.assert_allclose(res.record.error_enu_m, np.tile(OFFSET_ENU_M, (20, 1)), rtol=0,
                               atol=1e-5)  # fmt: skip
    assert np.all(res.record.keepout_radius_m == KEEPOUT_M)
    assert (np.median(res.record.pdop_gnss), np.median(res.record.pdop_aug)) == (
        PDOP_GNSS, PDOP_AUG,
    )  # fmt: skip
    assert res.counters.waypoints_sent == 20  # the live run's SET_POSITION_TARGET_GLOBAL_INT


def test_the_dashboard_draws_the_replay(own, capsys):
    rc = replay.main([str(own), "--dashboard"])
    assert rc == 0 and "replayed run: 20 of 20 epochs" in capsys.readouterr().out


def test_strategy_note_says_what_a_recorded_ugv_means():
    note = replay.strategy_note("regional", "greedy")
    assert "cannot be moved after the fact" in note and "'greedy' path" in note
    assert "as in the recorded run" in replay.strategy_note("greedy", "greedy")


# ------------------------------------------------------------------- pacing and progress


class FakeClock:
    def __init__(self):
        self.now = 100.0
        self.sleeps: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s


def test_pacer_paces_to_speed_times_real_time():
    fc = FakeClock()
    p = Pacer(2.0, clock=fc.clock, sleep=fc.sleep)
    recs = [(t, None) for t in (10.0, 10.5, 11.0, 13.0)]
    assert list(paced(recs, p)) == recs
    np.testing.assert_allclose(fc.sleeps, [0.25, 0.25, 1.0], rtol=0, atol=1e-12)
    assert fc.now == pytest.approx(100.0 + 3.0 / 2.0) and p.waited_s == pytest.approx(1.5)


def test_pacer_does_not_sleep_when_behind_or_backwards_or_after_a_gap():
    fc = FakeClock()
    p = Pacer(1.0, clock=fc.clock, sleep=fc.sleep, max_gap_s=5.0)
    p.wait(0.0)
    fc.now += 2.0  # the consumer was slow: 2 s behind at t = 1
    p.wait(1.0)
    p.wait(0.5)  # time stepped back
    p.wait(100.0)  # a logger pause: restart, do not wait 99 s
    p.wait(100.5)
    assert fc.sleeps == [pytest.approx(0.5)]


def test_speed_max_never_sleeps_and_parse_speed():
    fc = FakeClock()
    p = Pacer(None, clock=fc.clock, sleep=fc.sleep)
    for t in range(100):
        p.wait(float(t))
    assert fc.sleeps == [] and p.waited_s == 0.0
    assert parse_speed("max") is None and parse_speed("MAX") is None and parse_speed("4") == 4.0
    for bad in ("0", "-1", "inf", "nan", "quick"):
        with pytest.raises(ValueError):
            parse_speed(bad)
    with pytest.raises(ValueError):
        Pacer(0.0)


def test_track_bytes_advances_by_what_was_read(own):
    r = TlogReader(own)
    steps: list[int] = []
    n = sum(1 for _ in track_bytes(iter(r), lambda: r.stats.pos_bytes, steps.append, step=4096))
    assert n == r.stats.records and sum(steps) == own.stat().st_size
    assert all(s >= 4096 for s in steps[:-1])


def test_byte_progress_bar_renders(capsys):
    with progress(True, 1000, "replay", unit="bytes") as advance:
        advance(600)
        advance(400)
    assert "replay" in capsys.readouterr().err
    with progress(False, 10, "x") as advance:
        advance()


# ------------------------------------------------------------------- what a person reads


def test_a_lockstep_logs_span_and_rates_are_in_the_datas_own_time(tmp_path):
    """A recorder ten times faster than the data (a lockstep run): the rates per second of
    data time (HIL_SENSOR's own clock), not of the records' stamps."""
    from coopnav_tools.logsummary import render_text, summarize

    path = tmp_path / "fast.tlog"
    w = write_world_tlog(path, seconds=20.0, wall_speed=10.0)
    s = summarize(path)
    assert s.faster_than_real_time
    assert s.data_duration_s == pytest.approx(20.0, abs=0.02)
    assert s.duration_s == pytest.approx(2.0, abs=0.05)
    hil = next(m for m in s.messages if m.name == "HIL_SENSOR")
    assert hil.rate_hz == pytest.approx(w.scenario.imu_hz, rel=0.01)
    text = render_text(s)
    assert "data time" in text and "recorded in 2.0 s of wall time" in text
    assert s.to_json()["rates_over"] == "data"


def test_a_real_time_log_keeps_its_record_stamps(own):
    from coopnav_tools.logsummary import summarize

    s = summarize(own)
    assert not s.faster_than_real_time and s.data_duration_s == pytest.approx(
        s.duration_s, abs=0.05
    )


def test_the_sky_mask_comes_from_the_log_or_the_scenario(tmp_path, capsys):
    path = tmp_path / "named.tlog"
    w = write_world_tlog(path, seconds=10.0, announce=True)
    assert replay.recorded_scenario(TlogReader(path)) == ("building", 1)
    mask = replay.scenario_mask("building", 1)
    np.testing.assert_array_equal(mask.profile_deg(1.0)[1], w.mask.profile_deg(1.0)[1])
    rc, out, _ = _cli([path, "--report", tmp_path / "a"], capsys)
    assert rc == 0 and "without a mask" not in out
    plain = tmp_path / "plain.tlog"
    write_world_tlog(plain, seconds=10.0)
    assert replay.recorded_scenario(TlogReader(plain)) is None
    rc, out, _ = _cli([plain, "--report", tmp_path / "b"], capsys)
    assert rc == 0 and "sky.png without a mask: the log does not name its scenario" in out
    rc, out, _ = _cli([plain, "--report", tmp_path / "c", "--scenario", "building", "--seed", "1"],
                      capsys)  # fmt: skip
    assert rc == 0 and "without a mask" not in out


def test_the_result_line_comes_last_after_the_notes(own, tmp_path, capsys):
    rc, out, _ = _cli([own, "--strategy", "regional", "--report", tmp_path / "r"], capsys)
    lines = out.strip().splitlines()
    assert rc == 0 and lines[-1].startswith(f"{own}: replayed run: ")
    assert sum("replayed run:" in ln for ln in lines) == 1
    assert any("--strategy regional" in ln for ln in lines[:-1])


@pytest.mark.parametrize(
    "flag, target, says",
    [
        ("--report", "/proc/nope", "cannot write into /proc/nope"),
        ("--export", "/proc/nope", "cannot write into /proc/nope"),
        ("--json", "/proc/nope.json", "cannot write /proc/nope.json"),
    ],
)
def test_an_output_that_cannot_be_written_fails_before_the_replay(own, capsys, flag, target, says):
    rc, out, err = _cli([own, flag, target], capsys)
    assert rc == 2 and says in err and len(err.strip().splitlines()) == 1
    assert "replayed run" not in out and "What the filter needs" not in out
