"""MAVProxy (child processes, stopped by the ``spawn`` fixture) connects to either simulated
system, forwards its traffic and, as the UGV's operator, switches it to GUIDED and arms
it; the companion, which waits for the operator by default, then steers it through
MAVProxy."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from collections import Counter
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import pytest

from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameParser
from coopnav_mav.link.tlog import iter_tlog
from coopnav_mav.link.transports import Link

from appkit import app_thread, wait_until
from testkit import free_udp_port

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
HAVE_MAVPROXY = MAVPROXY.exists() or shutil.which("mavproxy.py") is not None
# MAVProxy runs --cmd before it has seen the vehicle (no mode names yet): repeated once a
# second, the commands take as soon as it has; what an operator at its prompt would type
OPERATOR = "repeat add 1 mode guided; repeat add 1 arm throttle"

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not HAVE_MAVPROXY, reason="no MAVProxy (pip install MAVProxy)"),
]


def _mavproxy(spawn, d: Path, master_port: int, out_port: int, *extra: str):
    exe = str(MAVPROXY if MAVPROXY.exists() else shutil.which("mavproxy.py"))
    d.mkdir()
    log = open(d / "out.txt", "w")  # noqa: SIM115 (closed by the child's end)
    return spawn(
        [sys.executable, exe, f"--master=udpin:127.0.0.1:{master_port}",
         f"--out=udpout:127.0.0.1:{out_port}", "--non-interactive", f"--state-basedir={d}",
         f"--logfile={d / 'mav.tlog'}", *extra],
        cwd=d, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
    )  # fmt: skip


def _sim(spawn, uav: str, ugv: str, *extra: str):
    return spawn(
        [sys.executable, "-m", "sitl_sim", "--uav", uav, "--ugv", ugv, "--scenario", "open-sky",
         "--quiet", *extra],
        stderr=subprocess.DEVNULL,
    )  # fmt: skip


def test_mavproxy_connects_to_the_uav_and_the_ugv_and_arms_the_ugv(tmp_path, spawn):
    masters = {"uav": free_udp_port(), "ugv": free_udp_port()}
    outs = {"uav": free_udp_port(), "ugv": free_udp_port()}
    with ExitStack() as stack:
        listeners = {
            k: stack.enter_context(Link(f"udpin:127.0.0.1:{p}", sysid=250)) for k, p in outs.items()
        }
        procs = [  # MAVProxy listens; the sim sends to it
            _mavproxy(spawn, tmp_path / "uav", masters["uav"], outs["uav"]),
            _mavproxy(spawn, tmp_path / "ugv", masters["ugv"], outs["ugv"], f"--cmd={OPERATOR}"),
            _sim(spawn, f"udpout:127.0.0.1:{masters['uav']}", f"udpout:127.0.0.1:{masters['ugv']}",
                 "--duration", "120"),
        ]  # fmt: skip
        seen = {k: Counter() for k in listeners}
        modes = []  # (custom_mode, armed) of the UGV's heartbeats, as forwarded

        def text(k: str) -> str:
            return (tmp_path / k / "out.txt").read_text()

        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            for name, lk in listeners.items():
                for fr in lk.recv_frames():
                    seen[name][(fr.sysid, fr.msgid)] += 1
                    if name == "ugv" and (fr.sysid, fr.msgid) == (2, 0):
                        hb = lk.codec.message(fr)
                        modes.append((hb.custom_mode, bool(hb.base_mode & 128)))
            if (
                seen["uav"][(1, 107)] >= 50  # HIL_SENSOR forwarded by MAVProxy
                and seen["ugv"][(2, 33)] >= 1  # GLOBAL_POSITION_INT
                and "Detected vehicle 1:1" in text("uav")
                and modes
                and modes[-1] == (15, True)
            ):
                break
            time.sleep(0.05)
        assert "Detected vehicle 1:1" in text("uav"), text("uav")[-2000:]
        assert "Detected vehicle 2:1" in text("ugv"), text("ugv")[-2000:]
        assert modes[0] == (4, False)  # it booted in HOLD, disarmed
        assert modes[-1] == (15, True), modes  # MAVProxy's "mode guided", "arm throttle" took
        assert "ARMED" in text("ugv") and "GUIDED" in text("ugv")  # Rover mode names
        assert seen["uav"][(1, 0)] >= 1 and seen["uav"][(1, 107)] >= 50
        assert all(p.poll() is None for p in procs)


def test_the_companion_waits_for_the_operator_and_steers_through_mavproxy(tmp_path, spawn):
    """The UGV link runs through MAVProxy (a real Rover's telemetry: no coopnav messages on
    it), whose operator puts the UGV in GUIDED and arms it.  The companion (no ``--arm``)
    commands neither, and steers once the UGV is ready."""
    master = free_udp_port()
    tlog = tmp_path / "companion.tlog"
    with app_thread(arm=False, tlog=str(tlog)) as (app, pu, pg):
        _mavproxy(spawn, tmp_path / "ugv", master, pg, f"--cmd={OPERATOR}")
        _sim(spawn, f"udpout:127.0.0.1:{pu}", f"udpout:127.0.0.1:{master}",
             "--duration", "120", "--speed", "4", "--seed", "3")  # fmt: skip
        assert wait_until(lambda: app.sup.mode is not None, 20), "no UGV heartbeat"
        assert wait_until(lambda: app.sup.counters["target_confirmed"] >= 3, 40), (
            app.status,
            dict(app.sup.counters),
        )
        assert app.sup.ready
        p0 = app.companion.ugv.pos_ecef_m
        assert wait_until(lambda: np.linalg.norm(app.companion.ugv.pos_ecef_m - p0) > 1.5, 15)
    c = Codec()
    p = FrameParser(c.crc_extra)
    ours = Counter(
        c.message(fr).get_type() for _t, raw in iter_tlog(tlog) for fr in p.feed(raw)
        if fr.sysid == 250 and c.message(fr) is not None
    )  # fmt: skip
    assert ours["COMMAND_LONG"] == 0 and ours["SET_MODE"] == 0  # nothing but the operator's
    assert ours["SET_POSITION_TARGET_GLOBAL_INT"] == app.sup.counters["waypoints_sent"] + (
        app.sup.counters["target_resent"] + app.sup.counters["stops"]
    )
    assert app.sup.counters["mode_commands"] == 0 and app.sup.commands_sent == {
        "GUIDED": 0,
        "arm": 0,
    }
