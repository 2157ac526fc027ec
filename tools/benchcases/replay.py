"""Log-reading benchmarks, on the real ArduPlane SITL tlog (tests/data/mavlink, 23,894
MAVLink 1 messages, 957 kB), each call one whole pass over the file:

* ``tlog_parse_pymavlink``: pymavlink's own tlog reader (``mavutil.mavlink_connection``,
  its default dialect), every message decoded into an object -- the baseline the goal
  quotes (about 25,000 messages/s);
* ``tlog_read_ours``: :class:`coopnav_tools.logread.TlogReader`, every record's frame
  checked (timestamp window, length, CRC with the dialect's CRC_EXTRA) and cut out, not
  decoded (the replay's codec decodes what it uses).

Both return ``{"messages", "messages_per_s"}`` in ``extra``.  On our own tlog (a seeded
lockstep ``coopnav demo --tlog`` of :data:`OWN_DURATION_S`, made once per bench run in a
temporary directory, urban-canyon seed 2, feasible: some 380 frames per second of flight):

* ``replay_rate``: :func:`coopnav_tools.replay.run_companion` over the file, every frame
  through our framer, codec, the epoch assembler, ``Companion.step`` (the filter and the
  planner each epoch) and the record -- the replay end to end (goal >= 15,000 messages/s);
* ``tlog_parse_pymavlink_own``: the bare pymavlink parse of the same file (our dialect's
  generated ``MAVLink.parse_buffer`` on each record, every message decoded into an object),
  the baseline beside it.
"""

from __future__ import annotations

import time
from pathlib import Path

SITL_TLOG = Path(__file__).resolve().parents[2] / "tests/data/mavlink/uavlogviewer_vtol_sitl.tlog"


def _rate(count) -> dict:
    t0 = time.perf_counter()
    n = count()
    dt = time.perf_counter() - t0
    return {"messages": n, "messages_per_s": n / dt}


def _pymavlink():
    from coopnav_mav.link.logformats import pymavlink_tlog_count

    def run():
        return _rate(lambda: sum(pymavlink_tlog_count(SITL_TLOG).values()))

    return run


def _ours():
    from coopnav_tools.logread import TlogReader

    reader = TlogReader(SITL_TLOG)

    def run():
        return _rate(lambda: sum(1 for _ in reader))

    return run


OWN_DURATION_S = 300
_OWN: dict[str, Path] = {}


def _own_tlog() -> Path:
    """The demo's tlog (made on first use, kept for the bench run's other case)."""
    if "path" not in _OWN:
        import atexit
        import shutil
        import subprocess
        import sys
        import tempfile

        d = tempfile.mkdtemp(prefix="coopnav-bench-")
        atexit.register(shutil.rmtree, d, True)
        path = Path(d) / "demo.tlog"
        subprocess.run(
            [sys.executable, "-m", "coopnav_mav", "demo", "--clock", "lockstep", "--headless",
             "--scenario", "urban-canyon", "--seed", "2", "--duration", str(OWN_DURATION_S),
             "--tlog", str(path)],
            check=True, capture_output=True, timeout=600,
        )  # fmt: skip
        _OWN["path"] = path
    return _OWN["path"]


def _replay_rate():
    from coopnav_mav.cliutil import settled_heap
    from coopnav_tools.logread import TlogReader
    from coopnav_tools.replay import recorded_strategy, run_companion

    path = _own_tlog()
    strategy = recorded_strategy(TlogReader(path))

    def run():
        with settled_heap():  # as coopnav replay replays
            t0 = time.perf_counter()
            res = run_companion(TlogReader(path), strategy)
            dt = time.perf_counter() - t0
        n = res.counters.messages_in + res.counters.messages_out
        return {"messages": n, "messages_per_s": n / dt, "epochs": res.record.n_epochs}

    return run


def _pymavlink_own():
    from coopnav_mav.link.codec import Codec
    from coopnav_tools.logread import TlogReader

    path = _own_tlog()
    m = Codec().m  # our dialect's generated pymavlink module
    reader = TlogReader(path)

    def count() -> int:
        mav = m.MAVLink(None)
        mav.robust_parsing = True
        n = 0
        for _t, raw in reader:
            n += len(mav.parse_buffer(raw) or ())
        return n

    return lambda: _rate(count)


CASES = {
    "tlog_parse_pymavlink": _pymavlink,
    "tlog_read_ours": _ours,
    "replay_rate": _replay_rate,
    "tlog_parse_pymavlink_own": _pymavlink_own,
}
REPEATS = {"tlog_parse_pymavlink": 5, "tlog_read_ours": 10, "replay_rate": 3,
           "tlog_parse_pymavlink_own": 5}  # fmt: skip
