"""``coopnav run`` and ``coopnav demo`` as real child processes: a port in use is one line
and exit 2; SIGTERM (status 0) and Ctrl-C (130) end a run cleanly, the summary written
with exactly the summary's keys and the tlog readable; the service's lines ("listening on",
progress, the end reason); no vehicle within ``--wait`` is status 1; ``--duration`` counts
from the first epoch; the demo starts the simulator, runs against it and leaves nothing
behind, not even after a ``kill -9``."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time

import pytest

from coopnav_mav.core.runrecord import SUMMARY_KEYS
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameParser
from coopnav_mav.link.tlog import iter_tlog

from appkit import sim_args, wait_until
from testkit import REPO, child, free_udp_port, sim_child

pytestmark = pytest.mark.integration
COOPNAV = [sys.executable, "-m", "coopnav_mav"]


def test_a_port_in_use_is_one_line_exit_2(capsys):
    from coopnav_mav.cli import main

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        code = main(["run", "--uav", f"udpin:127.0.0.1:{port}", "--ugv",
                     f"udpin:127.0.0.1:{free_udp_port()}", "--headless"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and f"UDP port {port} is in use" in err and err.count("\n") == 1


def _msgids(path, sysid: int) -> list[int]:
    c = Codec()
    p = FrameParser(c.crc_extra)
    return [fr.msgid for _t, raw in iter_tlog(path) for fr in p.feed(raw) if fr.sysid == sysid]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_stops_cleanly_on_a_signal(tmp_path, sig):
    pu, pg = free_udp_port(), free_udp_port()
    summary, tlog = tmp_path / "summary.json", tmp_path / "run.tlog"
    argv = [*COOPNAV, "run", "--uav", f"udpin:127.0.0.1:{pu}", "--ugv", f"udpin:127.0.0.1:{pg}",
            "--headless", "--arm", "--inject-gps-input", "--summary-json", str(summary), "--tlog", str(tlog)]  # fmt: skip
    with child(argv, stderr=subprocess.PIPE, text=True) as app, sim_child(
        *sim_args(pu, pg, "--scenario", "open-sky", "--seed", "2", "--duration", "600",
                  "--clock", "lockstep", "--lockstep-timeout", "30"),
        stderr=subprocess.DEVNULL,
    ):  # fmt: skip
        assert wait_until(lambda: tlog.exists() and tlog.stat().st_size > 200_000, 30)
        app.send_signal(sig)
        assert app.wait(timeout=15) == (130 if sig == signal.SIGINT else 0)
        err = app.stderr.read()
    assert "Traceback" not in err and err.startswith("coopnav run: ")
    first, *_, last = err.strip().splitlines()
    assert f"listening on udpin:127.0.0.1:{pu}" in first and "config defaults" in first
    assert last.startswith(f"coopnav run: stopped by {signal.Signals(sig).name}; ")
    s = json.loads(summary.read_text())
    assert tuple(s) == SUMMARY_KEYS
    assert s["strategy"] == "feasible" and s["messages_in"] > 1000 and s["waypoints_sent"] > 0
    assert s["rms_3d_m"] is not None  # the simulator's truth was there
    out = _msgids(tlog, 250)
    epochs = out.count(44402)  # COOPNAV_NAV_SOLUTION, one per epoch
    assert epochs >= 5 and out.count(44405) == epochs  # COOPNAV_EPOCH_ACK
    assert out.count(232) >= epochs - 3  # GPS_INPUT once the filter flies
    assert out.count(0) >= 1  # our HEARTBEAT


def test_demo_runs_the_simulator_and_stops_both(tmp_path):
    summary, tlog = tmp_path / "demo.json", tmp_path / "demo.tlog"
    t0 = time.monotonic()
    proc = subprocess.run(
        [*COOPNAV, "demo", "--clock", "lockstep", "--duration", "20", "--headless",
         "--summary-json", str(summary), "--tlog", str(tlog)],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert time.monotonic() - t0 < 60
    s = json.loads(summary.read_text())
    assert tuple(s) == SUMMARY_KEYS and s["strategy"] == "feasible"
    assert s["waypoints_sent"] >= 10 and s["ugv_path_m"] > 5.0
    assert s["epochs"] == 20 and s["availability"] == 1.0
    assert "the simulator finished" in proc.stderr and "Traceback" not in proc.stderr
    assert "at West Virginia University, Morgantown, WV" in proc.stderr  # a named place
    assert "20 of 20 epochs with a solution (100 %)" in proc.stderr and "n/a" not in proc.stderr
    assert _msgids(tlog, 1).count(107) == 20 * 100  # every HIL_SENSOR of the flight


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--scenario", "moon"], "coopnav demo: error: unknown scenario 'moon'"),
        (["--scenario", "nowhere.toml"], "coopnav demo: error: scenario file not found"),
        (["--constellation", "moon"], "coopnav demo: error: constellation: unknown"),
    ],
)
def test_demo_with_a_bad_scenario_says_so_before_anything_starts(argv, says):
    """The simulator checks the scenario first: one line, no run, no made-up summary."""
    t0 = time.monotonic()
    proc = subprocess.run([*COOPNAV, "demo", *argv, "--headless"], cwd=REPO,
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 2 and time.monotonic() - t0 < 30
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(says), lines
    assert "epochs" not in proc.stderr and "Traceback" not in proc.stderr


def test_no_vehicle_within_wait_is_status_1_with_the_reason():
    t0 = time.monotonic()
    p = subprocess.run(
        [*COOPNAV, "run", "--uav", f"udpin:127.0.0.1:{free_udp_port()}", "--ugv",
         f"udpin:127.0.0.1:{free_udp_port()}", "--headless", "--wait", "1.5"],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert p.returncode == 1, p.stderr
    assert 1.5 <= time.monotonic() - t0 < 30
    lines = p.stderr.strip().splitlines()
    assert "listening on udpin:127.0.0.1:" in lines[0] and len(lines) == 2, lines
    assert lines[1].startswith("coopnav run: no vehicle on the UAV link within 1.5 s; no epoch")


def test_duration_counts_from_the_first_epoch(tmp_path):
    """Nobody there for 3 s: a 4 s --duration has not run out; the vehicles come, and it
    ends after 4 s of their flight."""
    pu, pg = free_udp_port(), free_udp_port()
    summary = tmp_path / "s.json"
    argv = [*COOPNAV, "run", "--uav", f"udpin:127.0.0.1:{pu}", "--ugv", f"udpin:127.0.0.1:{pg}",
            "--headless", "--duration", "4", "--summary-json", str(summary)]  # fmt: skip
    with child(argv, stderr=subprocess.PIPE, text=True) as app:
        time.sleep(3.0)
        assert app.poll() is None  # still waiting
        with sim_child(*sim_args(pu, pg, "--scenario", "open-sky", "--duration", "60",
                                 "--clock", "lockstep", "--lockstep-timeout", "30"),
                       stderr=subprocess.DEVNULL):  # fmt: skip
            assert app.wait(timeout=60) == 0
        err = app.stderr.read()
    assert "coopnav run: 4 s of flight done (--duration); 5 of 5 epochs with a solution" in err, err
    assert json.loads(summary.read_text())["duration_s"] == pytest.approx(4.0)


def _children(pid: int) -> list[int]:
    from pathlib import Path

    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")  # a zombie has ended (it waits for init to reap it)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill_9_of_the_demo_leaves_no_simulator():
    demo = subprocess.Popen(
        [*COOPNAV, "demo", "--headless", "--clock", "realtime", "--duration", "300"],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    sims: list[int] = []

    def serving() -> list[int]:  # the simulator that serves (the demo's --check came first)
        found = []
        for pid in _children(demo.pid):
            try:
                cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
            except OSError:  # gone meanwhile (the check)
                continue
            if b"sitl_sim" in cmd and b"--parent-pid" in cmd:
                found.append(pid)
        return found

    try:
        assert wait_until(lambda: bool(sims.extend(serving()) or sims), 30)
        (sim,) = set(sims)
        time.sleep(1.0)  # it is serving
        demo.kill()  # SIGKILL: no handler, no finally, nothing of the demo runs
        demo.wait(timeout=10)
        assert wait_until(lambda: not _alive(sim), 10), "the simulator outlived the demo"
    finally:
        if demo.poll() is None:
            demo.kill()
        for pid in sims:
            if _alive(pid):
                import os

                os.kill(pid, signal.SIGKILL)


def test_headless_progress_every_30_s_while_waiting(capsys):
    """The loop's clock is the app's (here a hand-wound one): 100 s of waiting, three
    lines, at 30, 60 and 90 s."""
    from coopnav_mav.app.config import companion_config
    from coopnav_mav.app.runner import AppOptions, CompanionApp

    now = [0.0]
    opts = AppOptions(f"udpin:127.0.0.1:{free_udp_port()}", f"udpin:127.0.0.1:{free_udp_port()}",
                      progress=True)  # fmt: skip
    app = CompanionApp(opts, companion_config(), clock=lambda: now[0])
    try:
        for _ in range(100):
            now[0] += 1.0
            assert not app.step()
    finally:
        app.close()
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"coopnav: {t} s: waiting for the vehicles" for t in (30, 60, 90)]
