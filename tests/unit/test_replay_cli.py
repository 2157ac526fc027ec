"""``coopnav replay``: flags, the replay of our own tlog into a report and JSON, the
companion hook's seam, pacing and the byte progress bar."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopnav_mav.cliutil import OneLineParser
from coopnav_mav.core.runrecord import SUMMARY_KEYS
from coopnav_mav.core.types import GnssEpoch, NavSolution, PlannerStatus, UgvGoto
from coopnav_tools import replay
from coopnav_tools.logread import TlogReader
from coopnav_tools.progress import Pacer, paced, parse_speed, progress, track_bytes

from replaykit import KEEPOUT_M, OFFSET_ENU_M, PDOP_AUG, PDOP_GNSS, write_world_tlog
from testkit import DATA_DIR

SITL = DATA_DIR / "mavlink" / "uavlogviewer_vtol_sitl.tlog"


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    path = tmp_path_factory.mktemp("own") / "flight.tlog"
    write_world_tlog(path, seconds=20.0)
    return path


def _cli(argv, capsys):
    rc = replay.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_own_log_replays_into_report_and_json(own, tmp_path, capsys):
    rc, out, err = _cli([own, "--report", tmp_path / "rep", "--json", tmp_path / "r.json"], capsys)
    assert rc == 0 and err == "", err
    assert "the companion can run on this log" in out and "recorded run: 20 epochs" in out
    j = json.loads((tmp_path / "r.json").read_text())
    (e,) = j["logs"]
    assert e["mode"] == "recorded" and e["summary"]["companion_ready"]
    run = e["run"]
    assert tuple(run) == SUMMARY_KEYS
    np.testing.assert_allclose(run["rms_enu_m"], np.abs(OFFSET_ENU_M), rtol=0, atol=1e-5)
    assert (run["pdop_gnss_median"], run["pdop_aug_median"]) == (PDOP_GNSS, PDOP_AUG)
    assert run["strategy"] == "greedy" and run["uwb_used"] == 20
    assert run["messages_in"] == e["summary"]["messages_total"]
    assert run["waypoints_sent"] == 20  # the live run's SET_POSITION_TARGET_GLOBAL_INT
    assert run["ugv_path_m"] == pytest.approx(19.0, abs=1.5)  # 1 m an epoch, fix noise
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


# ------------------------------------------------------------------------ the hook's seam


def test_run_companion_feeds_inputs_to_step_and_outputs_to_the_record(own):
    """A stand-in for Companion.step answering each UAV GNSS epoch with a solution: the
    record's epochs are the step's, and the log's recorded outputs never reach it."""
    seen: list[type] = []

    def step(item):
        seen.append(type(item))
        if isinstance(item, GnssEpoch) and item.receiver == "uav":
            pos = np.array([4.0e6, 6.0e5, 4.9e6])
            return [NavSolution(item.t_gps_s, item.seq, pos, np.zeros(3), np.eye(3),
                                pdop_gnss=4.0)]  # fmt: skip
        return []

    res = replay.run_companion(TlogReader(own), "regional", step=step)
    assert res.mode == "replayed" and res.recorded_strategy == "greedy"
    assert not {NavSolution, PlannerStatus, UgvGoto} & set(seen)
    assert seen.count(GnssEpoch) == 40  # UAV and UGV receivers, 20 epochs each
    rec = res.record
    assert rec.n_epochs == 20 and np.all(rec.pdop_gnss == 4.0)
    assert res.counters.strategy == "regional" and res.counters.rejected == {}
    assert res.counters.waypoints_sent is None  # the record's own (none: the step sent none)


def test_recorded_mode_reads_the_live_runs_outputs(own):
    res = replay.run_companion(TlogReader(own))
    assert res.mode == "recorded" and res.record.n_epochs == 20
    np.testing.assert_allclose(res.record.error_enu_m, np.tile(OFFSET_ENU_M, (20, 1)), rtol=0,
                               atol=1e-5)  # fmt: skip
    assert np.all(res.record.keepout_radius_m == KEEPOUT_M)


def test_the_hook_says_it_is_not_plugged_in_yet():
    with pytest.raises(replay.CompanionUnavailable):
        replay.make_step("greedy")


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
