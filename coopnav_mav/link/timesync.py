"""TIMESYNC, MAVLink's time synchronisation, between the companion and an autopilot.

* **Used**: our requests (``tc1 = 0``, ``ts1`` our monotonic clock in ns, once every
  :data:`PERIOD_S`) come back with the autopilot's clock in ``tc1``.  Each round trip is a
  sample: at our midpoint ``(ts1 + now) / 2`` the autopilot's clock read ``tc1``, to within
  half the round trip.  A least-squares line through the last :data:`WINDOW` samples maps
  our clock to the autopilot's (its rate too: a simulator runs its clock at ``--speed``,
  real clocks drift by ppm); samples whose round trip exceeds :data:`RTT_FACTOR` times the
  window's shortest are left out (a queue delayed them).  The companion stamps its
  outputs in the autopilot's clock and gives their age on sending
  (GLOBAL_POSITION_SENSOR's ``processing_time``) from it.
* **Answered**: an autopilot's request (``tc1 = 0``) is answered with ``ts1`` echoed and
  ``tc1`` our clock: the autopilot's clock as mapped above (so an autopilot that converts
  our time stamps through its own synchronisation, as PX4 does, finds them at offset zero:
  they are in its clock already), our monotonic clock until the first round trip.

No state of the core: the clock (``now_ns``) is the caller's.
"""

from __future__ import annotations

from collections import deque

import numpy as np

PERIOD_S = 1.0
WINDOW = 8
RTT_FACTOR = 3.0
MAX_PENDING = 16


class TimeSync:
    """One peer's clock seen from ours (module docstring)."""

    def __init__(self) -> None:
        self.samples: deque[tuple[float, float, float]] = deque(maxlen=WINDOW)  # local, remote, rtt
        self._pending: deque[int] = deque(maxlen=MAX_PENDING)  # our ts1 awaiting an answer
        self._next_ns = 0
        self._fit: tuple[float, float, float] | None = None  # (local_ref, remote_ref, rate)
        self.answered = 0  # requests of the peer we answered
        self.rtt_ns: float | None = None  # the last accepted round trip

    @property
    def synced(self) -> bool:
        return self._fit is not None

    def remote_ns(self, local_ns: int) -> int | None:
        """The peer's clock at our ``local_ns`` (None before the first round trip)."""
        if self._fit is None:
            return None
        l0, r0, rate = self._fit
        return round(r0 + rate * (local_ns - l0))

    def request(self, m, now_ns: int):
        """Our TIMESYNC request when one is due (else None)."""
        if now_ns < self._next_ns:
            return None
        self._next_ns = now_ns + round(PERIOD_S * 1e9)
        self._pending.append(now_ns)
        return m.MAVLink_timesync_message(0, now_ns)

    def handle(self, m, msg, now_ns: int):
        """A TIMESYNC from the peer: the answer to send to a request (else None)."""
        if msg.tc1 == 0:
            self.answered += 1
            ours = self.remote_ns(now_ns)
            return m.MAVLink_timesync_message(ours if ours is not None else now_ns, msg.ts1)
        if msg.ts1 in self._pending:
            self._pending.remove(msg.ts1)
            self._sample(msg.ts1, msg.tc1, now_ns)
        return None

    def _sample(self, ts1: int, tc1: int, now_ns: int) -> None:
        rtt = float(now_ns - ts1)
        if rtt < 0:
            return
        self.samples.append((0.5 * (ts1 + now_ns), float(tc1), rtt))
        s = np.array(self.samples)
        keep = s[:, 2] <= RTT_FACTOR * max(float(s[:, 2].min()), 1e5)  # 0.1 ms floor
        loc, rem = s[keep, 0], s[keep, 1]
        l0, r0 = float(loc[-1]), float(rem[-1])
        rate = 1.0
        if len(loc) >= 2 and loc[-1] - loc[0] > 0.5e9:  # half a second of baseline
            rate, at_l0 = (float(v) for v in np.polyfit(loc - l0, rem - r0, 1))
            r0 += at_l0
        self._fit = (l0, r0, rate)
        self.rtt_ns = rtt
