"""``coopnav replay`` against a live run: a seeded lockstep ``coopnav demo --tlog`` (two
real processes over UDP), replayed through the same ``Companion.step``, gives the live
run's summary exactly and, frame for frame, the same COOPNAV_NAV_SOLUTION payloads the
live companion sent; another strategy is planned and says what a recorded UGV means; a
log cut by a killed process replays up to its last whole frame."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from coopnav_mav.core.types import NavSolution, PlannerStatus
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameParser
from coopnav_mav.link.tlog import iter_tlog
from coopnav_tools import replay
from coopnav_tools.logread import TlogReader

from testkit import REPO

pytestmark = pytest.mark.integration
COOPNAV = [sys.executable, "-m", "coopnav_mav"]
DURATION_S = 40
SOLUTION_ID = 44402  # COOPNAV_NAV_SOLUTION


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    tlog, summary = d / "demo.tlog", d / "demo.json"
    proc = subprocess.run(
        [*COOPNAV, "demo", "--clock", "lockstep", "--duration", str(DURATION_S), "--headless",
         "--tlog", str(tlog), "--summary-json", str(summary)],
        cwd=REPO, capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return tlog, json.loads(summary.read_text())


def _sent_solutions(path) -> dict[int, bytes]:
    """The live companion's COOPNAV_NAV_SOLUTION payloads (component 191) by epoch."""
    c = Codec()
    p = FrameParser(c.crc_extra)
    out = {}
    for _t, raw in iter_tlog(path):
        for fr in p.feed(raw):
            if fr.compid == 191 and fr.msgid == SOLUTION_ID:
                (sol,) = [i for i in c.decode(fr) if isinstance(i, NavSolution)]
                out[sol.epoch_seq] = fr.payload
    return out


def test_the_replay_gives_the_live_summary_exactly(live, tmp_path):
    tlog, summary = live
    out = tmp_path / "r.json"
    proc = subprocess.run([*COOPNAV, "replay", str(tlog), "--json", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    (e,) = json.loads(out.read_text())["logs"]
    assert e["mode"] == "replayed" and e["notes"] == []
    assert e["run"] == summary  # every key, every float, bit for bit


def test_the_replayed_solutions_are_the_ones_sent_byte_for_byte(live):
    tlog, summary = live
    res = replay.run_companion(TlogReader(tlog), keep_outputs=True)
    sols = [o for o in res.outputs if isinstance(o, NavSolution)]
    assert len(sols) == DURATION_S and res.recorded_strategy == "feasible"
    sent = _sent_solutions(tlog)
    enc = Codec().encode
    for sol in sols:
        ((msgid, _crc, payload),) = enc(sol)
        assert msgid == SOLUTION_ID
        assert payload.rstrip(b"\0") == sent[sol.epoch_seq].rstrip(b"\0"), sol.epoch_seq
    assert len(sent) == len(sols)  # the live run sent no solution the replay lacks


def test_another_strategy_is_planned_and_said_what_it_means(live, tmp_path, capsys):
    tlog, summary = live
    rc = replay.main([str(tlog), "--strategy", "regional", "--json", str(tmp_path / "r.json")])
    out = capsys.readouterr().out
    assert rc == 0
    (e,) = json.loads((tmp_path / "r.json").read_text())["logs"]
    assert e["run"]["strategy"] == "regional"
    assert any("cannot be moved after the fact" in n for n in e["notes"]), e["notes"]
    assert "'feasible' path" in " ".join(out.split())
    res = replay.run_companion(TlogReader(tlog), "regional", keep_outputs=True)
    statuses = [o for o in res.outputs if isinstance(o, PlannerStatus)]
    assert statuses and {s.strategy for s in statuses} == {"regional"}


def test_a_log_cut_by_a_killed_process_replays_to_its_last_whole_frame(live, tmp_path, capsys):
    tlog, _summary = live
    data = tlog.read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: len(data) // 2 + 7])  # mid-record
    rc = replay.main([str(cut), "--json", str(tmp_path / "r.json")])
    out = " ".join(capsys.readouterr().out.split())
    assert rc == 0 and "torn last record" in out
    (e,) = json.loads((tmp_path / "r.json").read_text())["logs"]
    n = e["run"]["duration_s"]
    assert e["mode"] == "replayed" and 0 < n < DURATION_S, (e["mode"], n, e.get("notes"))
