"""MAVProxy (child processes, stopped by the ``spawn`` fixture) connects to either simulated system and forwards its traffic."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from collections import Counter
from contextlib import ExitStack
from pathlib import Path

import pytest

from coopnav_mav.link.transports import Link

from testkit import free_udp_port

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


@pytest.mark.skipif(not MAVPROXY.exists() and not shutil.which("mavproxy.py"), reason="no MAVProxy")
def test_mavproxy_connects_to_the_uav_and_the_ugv(tmp_path, spawn):
    exe = str(MAVPROXY if MAVPROXY.exists() else shutil.which("mavproxy.py"))
    masters = {"uav": free_udp_port(), "ugv": free_udp_port()}
    outs = {"uav": free_udp_port(), "ugv": free_udp_port()}
    with ExitStack() as stack:
        listeners = {
            k: stack.enter_context(Link(f"udpin:127.0.0.1:{p}", sysid=250)) for k, p in outs.items()
        }
        procs = []
        for name in ("uav", "ugv"):  # MAVProxy listens; the sim sends to it
            d = tmp_path / name
            d.mkdir()
            log = stack.enter_context(open(d / "out.txt", "w"))
            procs.append(spawn(
                [sys.executable, exe, f"--master=udpin:127.0.0.1:{masters[name]}",
                 f"--out=udpout:127.0.0.1:{outs[name]}", "--non-interactive",
                 f"--state-basedir={d}", f"--logfile={d / 'mav.tlog'}"],
                cwd=d, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            ))  # fmt: skip
        procs.append(spawn(
            [sys.executable, "-m", "sitl_sim", "--uav", f"udpout:127.0.0.1:{masters['uav']}",
             "--ugv", f"udpout:127.0.0.1:{masters['ugv']}", "--scenario", "open-sky",
             "--duration", "120", "--quiet"],
            stderr=subprocess.DEVNULL,
        ))  # fmt: skip
        seen = {k: Counter() for k in listeners}
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            for name, lk in listeners.items():
                for fr in lk.recv_frames():
                    seen[name][(fr.sysid, fr.msgid)] += 1
            text = {k: (tmp_path / k / "out.txt").read_text() for k in outs}
            if (
                seen["uav"][(1, 107)] >= 50  # HIL_SENSOR forwarded by MAVProxy
                and seen["ugv"][(2, 33)] >= 1  # GLOBAL_POSITION_INT
                and "Detected vehicle 1:1" in text["uav"]
                and "Detected vehicle 2:1" in text["ugv"]
                and "GUIDED" in text["ugv"]
            ):
                break
            time.sleep(0.05)
        text = {k: (tmp_path / k / "out.txt").read_text() for k in outs}
        assert "Detected vehicle 1:1" in text["uav"], text["uav"][-2000:]
        assert "Detected vehicle 2:1" in text["ugv"], text["ugv"][-2000:]
        assert "GUIDED" in text["ugv"] and "ARMED" in text["ugv"]  # Rover mode names
        assert seen["uav"][(1, 0)] >= 1 and seen["uav"][(1, 107)] >= 50
        assert seen["ugv"][(2, 0)] >= 1 and seen["ugv"][(2, 33)] >= 1
        assert all(p.poll() is None for p in procs)
