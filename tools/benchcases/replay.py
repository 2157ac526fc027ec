"""Log-reading benchmarks, on the real ArduPlane SITL tlog (tests/data/mavlink, 23,894
MAVLink 1 messages, 957 kB), each call one whole pass over the file:

* ``tlog_parse_pymavlink``: pymavlink's own tlog reader (``mavutil.mavlink_connection``,
  its default dialect), every message decoded into an object -- the baseline the issue
  quotes (about 25,000 messages/s);
* ``tlog_read_ours``: :class:`coopnav_tools.logread.TlogReader`, every record's frame
  checked (timestamp window, length, CRC with the dialect's CRC_EXTRA) and cut out, not
  decoded (the replay's codec decodes what it uses).

Both return ``{"messages", "messages_per_s"}`` in ``extra``.  The end-to-end
``replay_rate`` (through the filter) is the companion's, added with it.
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


CASES = {"tlog_parse_pymavlink": _pymavlink, "tlog_read_ours": _ours}
REPEATS = {"tlog_parse_pymavlink": 5, "tlog_read_ours": 10}
