"""MAVProxy (a child process) connects to either simulated system and forwards its traffic."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from coopnav_mav.link.transports import Link

REPO = Path(__file__).resolve().parents[2]
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.mark.skipif(not MAVPROXY.exists() and not shutil.which("mavproxy.py"), reason="no MAVProxy")
def test_mavproxy_connects_to_the_uav_and_the_ugv(tmp_path):
    exe = str(MAVPROXY if MAVPROXY.exists() else shutil.which("mavproxy.py"))
    masters = {"uav": free_port(), "ugv": free_port()}
    outs = {"uav": free_port(), "ugv": free_port()}
    listeners = {k: Link(f"udpin:127.0.0.1:{p}", sysid=250) for k, p in outs.items()}
    procs: list[subprocess.Popen] = []
    logs = {}
    try:
        for name in ("uav", "ugv"):  # MAVProxy listens; the sim sends to it
            d = tmp_path / name
            d.mkdir()
            logs[name] = open(d / "out.txt", "w")  # noqa: SIM115 - closed below
            procs.append(subprocess.Popen(
                [sys.executable, exe, f"--master=udpin:127.0.0.1:{masters[name]}",
                 f"--out=udpout:127.0.0.1:{outs[name]}", "--non-interactive",
                 f"--state-basedir={d}", f"--logfile={d / 'mav.tlog'}"],
                cwd=d, stdout=logs[name], stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            ))  # fmt: skip
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "sitl_sim", "--uav", f"udpout:127.0.0.1:{masters['uav']}",
             "--ugv", f"udpout:127.0.0.1:{masters['ugv']}", "--scenario", "open-sky",
             "--duration", "120", "--quiet"],
            cwd=REPO, stderr=subprocess.DEVNULL,
        ))  # fmt: skip
        seen = {k: Counter() for k in listeners}
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            for name, lk in listeners.items():
                for fr in lk.recv_frames():
                    seen[name][(fr.sysid, fr.msgid)] += 1
            text = {k: (tmp_path / k / "out.txt").read_text() for k in logs}
            if (
                seen["uav"][(1, 107)] >= 50  # HIL_SENSOR forwarded by MAVProxy
                and seen["ugv"][(2, 33)] >= 1  # GLOBAL_POSITION_INT
                and "Detected vehicle 1:1" in text["uav"]
                and "Detected vehicle 2:1" in text["ugv"]
                and "GUIDED" in text["ugv"]
            ):
                break
            time.sleep(0.05)
        text = {k: (tmp_path / k / "out.txt").read_text() for k in logs}
        assert "Detected vehicle 1:1" in text["uav"], text["uav"][-2000:]
        assert "Detected vehicle 2:1" in text["ugv"], text["ugv"][-2000:]
        assert "GUIDED" in text["ugv"] and "ARMED" in text["ugv"]  # Rover mode names
        assert seen["uav"][(1, 0)] >= 1 and seen["uav"][(1, 107)] >= 50
        assert seen["ugv"][(2, 0)] >= 1 and seen["ugv"][(2, 33)] >= 1
        assert all(p.poll() is None for p in procs)
    finally:
        for p in procs:
            _stop(p)
        for lk in listeners.values():
            lk.close()
        for f in logs.values():
            f.close()
