"""The companion application over real UDP: ``coopnav-sim`` in lockstep as a child process,
the companion (``coopnav_mav.app.runner.CompanionApp``) against it, both on this machine.

* ``pipeline_udp_600s``: a 600 s urban-canyon flight (100 Hz IMU, 1 Hz GNSS and UWB,
  strategy feasible) from starting the simulator to its FINISHED: decoding, ordering, the
  filter, the planner, the answers.  Goal <= 6 s (>= 100x real time).  ``extra`` splits it
  into the simulator's start-up and the flight;
* ``pipeline_udp_600s_dashboard``: the same with the live dashboard drawing at 10 Hz from
  its thread onto a null console (the cost of the dashboard to the pipeline);
* ``pipeline_udp_600s_null``: the same flight answered by the handshake's stand-in
  (:class:`~sitl_sim.standin.NullCompanion`, no filter): the simulator's own
  pace, the floor of the two above;
* ``epoch_to_waypoint_latency``: over the 600 s flight, from the kernel's arrival time of
  an epoch's last datagram (the later link's COOPNAV_SIM_STATUS WAITING) to the send of
  its waypoint; p50/p99/max in ``extra``, one flight a repeat (goal p99 <= 10 ms in each
  of three);
* ``companion_rss_1h``: ``coopnav run`` as its own process through a 1 h lockstep flight;
  its resident set sampled every 2 s, peak and growth in ``extra``: the growth over the
  flight after its first 10 min, per hour of flight (goal <= 200 MB peak, <= 1 MB/h).
  Measured once in setup.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from coopnav_mav.link.transports import free_udp_port

REPO = Path(__file__).resolve().parents[2]
SCENARIO = ("--scenario", "urban-canyon", "--seed", "2")
RSS_SAMPLE_S = 2.0


def _sim(pu: int, pg: int, duration_s: float) -> subprocess.Popen:
    argv = [sys.executable, "-m", "sitl_sim", "--uav", f"udpout:127.0.0.1:{pu}",
            "--ugv", f"udpout:127.0.0.1:{pg}", *SCENARIO, "--duration", f"{duration_s:g}",
            "--clock", "lockstep", "--quiet"]  # fmt: skip
    return subprocess.Popen(argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _app_flight(duration_s: float, *, dashboard: bool = False, latency: bool = False) -> dict:
    from rich.console import Console

    from coopnav_mav.app.config import companion_config
    from coopnav_mav.app.runner import AppOptions, CompanionApp
    from coopnav_mav.cliutil import settled_heap

    pu, pg = free_udp_port(), free_udp_port()
    console = None
    if dashboard:
        console = Console(file=open(os.devnull, "w"), force_terminal=True, width=120)  # noqa: SIM115
    opts = AppOptions(f"udpin:127.0.0.1:{pu}", f"udpin:127.0.0.1:{pg}", arm=True)
    app = CompanionApp(opts, companion_config(), console=console, record_latency=latency)
    t0 = time.perf_counter()
    sim = _sim(pu, pg, duration_s)
    first = None
    try:
        if app.dashboard is not None:
            app.dashboard.start()
        with settled_heap():  # as CompanionApp.run (coopnav run) loops
            while not app.step():
                if first is None and app.epochs:
                    first = time.perf_counter()
    finally:
        app.close()
        sim.wait(timeout=30)
        if console is not None:
            console.file.close()
    t1 = time.perf_counter()
    out = {"epochs": app.epochs, "startup_s": (first or t1) - t0, "flight_s": t1 - (first or t1)}
    if dashboard:
        out["frames_drawn"] = app.dashboard.frames
    if latency:
        ms = np.array(app.latencies_s) * 1e3
        out |= {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
                "max_ms": float(ms.max()), "waypoints": int(ms.size)}  # fmt: skip
    return out


def _null_flight(duration_s: float) -> dict:
    from coopnav_mav.link.transports import Link
    from sitl_sim.standin import NullCompanion

    pu, pg = free_udp_port(), free_udp_port()
    with (
        Link(f"udpin:127.0.0.1:{pu}", sysid=250, compid=191) as ua,
        Link(f"udpin:127.0.0.1:{pg}", sysid=250, compid=191) as ug,
    ):
        t0 = time.perf_counter()
        sim = _sim(pu, pg, duration_s)
        c = NullCompanion(ua, ug)
        c.received = _Nowhere()  # it keeps every item otherwise
        first = None
        while not c.finished:
            c.step(0.05)
            if first is None and c.answered >= 0:
                first = time.perf_counter()
        sim.wait(timeout=30)
    t1 = time.perf_counter()
    return {"epochs": c.answered + 1, "startup_s": first - t0, "flight_s": t1 - first}


class _Nowhere(list):
    def append(self, _item) -> None:
        pass


def _pipeline():
    return lambda: _app_flight(600.0)


def _pipeline_dashboard():
    return lambda: _app_flight(600.0, dashboard=True)


def _pipeline_null():
    return lambda: _null_flight(600.0)


def _latency():
    return lambda: _app_flight(600.0, latency=True)


def _rss_1h():
    """``coopnav run`` against a 1 h lockstep flight; its VmRSS every RSS_SAMPLE_S."""
    pu, pg = free_udp_port(), free_udp_port()
    app = subprocess.Popen(
        [sys.executable, "-m", "coopnav_mav", "run", "--uav", f"udpin:127.0.0.1:{pu}",
         "--ugv", f"udpin:127.0.0.1:{pg}", "--headless", "--arm"],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    time.sleep(1.0)  # bound before the simulator sends
    sim = _sim(pu, pg, 3600.0)
    t0 = time.perf_counter()
    samples, peak = [], 0.0
    while app.poll() is None:
        rss, hwm = _proc_kb(app.pid)
        if rss:
            samples.append((time.perf_counter() - t0, rss / 1024.0))
            peak = max(peak, hwm / 1024.0)
        if sim.poll() is not None:
            app.terminate()
        time.sleep(RSS_SAMPLE_S)
    sim.wait(timeout=30)
    t = np.array([s[0] for s in samples])
    mb = np.array([s[1] for s in samples])
    wall = float(t[-1])
    half = t >= t[-1] / 2
    late = t >= wall / 6  # lockstep runs at an even pace: 10 min of the hour's flight
    slope = float(np.polyfit(t[half], mb[half], 1)[0]) if half.sum() > 2 else float("nan")
    slope10 = float(np.polyfit(t[late], mb[late], 1)[0]) if late.sum() > 2 else float("nan")
    result = {
        "peak_rss_mb": peak,
        "rss_mb_at_10pct": float(np.interp(0.1 * wall, t, mb)),
        "rss_mb_at_50pct": float(np.interp(0.5 * wall, t, mb)),
        "rss_mb_at_end": float(mb[-1]),
        "growth_mb_per_sim_hour_2nd_half": slope * wall,
        "growth_mb_per_sim_hour_after_10min": slope10 * wall,
        "wall_s": wall,
        "samples_mb": [round(float(v), 1) for v in mb[:: max(1, len(mb) // 20)]],
    }
    return lambda: dict(result)


def _proc_kb(pid: int) -> tuple[float, float]:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0.0, 0.0
    vals = {ln.split(":")[0]: ln.split()[1] for ln in text.splitlines() if ln.startswith("Vm")}
    return float(vals.get("VmRSS", 0)), float(vals.get("VmHWM", 0))


CASES = {
    "pipeline_udp_600s": _pipeline,
    "pipeline_udp_600s_dashboard": _pipeline_dashboard,
    "pipeline_udp_600s_null": _pipeline_null,
    "epoch_to_waypoint_latency": _latency,
    "companion_rss_1h": _rss_1h,
}
REPEATS = {
    "pipeline_udp_600s": 3,
    "pipeline_udp_600s_dashboard": 3,
    "pipeline_udp_600s_null": 3,
    "epoch_to_waypoint_latency": 3,
    "companion_rss_1h": 1,
}
