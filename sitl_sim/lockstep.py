"""The lockstep handshake between coopnav-sim and the companion (docs/protocol.md, "Lockstep handshake").

For every GNSS epoch ``k`` (the UAV receiver's ``GnssEpoch.epoch_seq``) the simulator

1. sends all data stamped up to and including the epoch (HIL_SENSOR ticks, COOPNAV_TRUTH,
   COOPNAV_GNSS_EPOCH + OBS, GPS_RAW_INT, RANGING_BEACON, the UGV's GLOBAL_POSITION_INT...),
2. ends it with COOPNAV_SIM_STATUS(epoch_seq=k, state=WAITING) on both links,
3. and computes the UGV's half of epoch ``k + 1`` (its commands applied, its move, its
   GNSS, the range) only once it holds **both**
   * a COOPNAV_NAV_SOLUTION with ``epoch_seq >= k`` on the UAV link, and
   * a COOPNAV_EPOCH_ACK with ``epoch_seq >= k`` on the UGV link (after the guided target,
     if any, that the companion sent for epoch ``k``: one sender's datagrams arrive in
     order on loopback, so the ack proves the target has been applied).

The UAV's ticks and GNSS epoch ``k + 1`` do not depend on the answer and may come first.
If either is missing after ``timeout_s`` the simulator prints one line naming what it waited
for and exits with status 3.  At the end of the scenario it sends
COOPNAV_SIM_STATUS(state=FINISHED).

:class:`EpochGate` is the simulator's half; the companion's is its app
(:mod:`coopnav_mav.app.runner`, the epoch rule :mod:`coopnav_mav.core.epochs`), or the
stand-in companion of the tests and benchmarks (:mod:`sitl_sim.standin`).
"""

from __future__ import annotations

from coopnav_mav.core.types import NavSolution
from coopnav_mav.link.messages import EpochAck

DEFAULT_TIMEOUT_S = 10.0
"""How long the simulator waits for the companion's answer to one epoch."""

STARTUP_TIMEOUT_S = 30.0
"""How long the simulator waits for the companion to appear on both links."""

EXIT_LOCKSTEP_TIMEOUT = 3


class LockstepTimeout(RuntimeError):
    """The companion did not answer an epoch in time (the message is the one-line error)."""


class EpochGate:
    """Tracks the companion's answers: the newest NAV_SOLUTION and EPOCH_ACK epochs."""

    __slots__ = ("nav_seq", "ack_seq", "ack_action")

    def __init__(self) -> None:
        self.nav_seq = -1
        self.ack_seq = -1
        self.ack_action = ""

    def offer_uav(self, item: object) -> None:
        if isinstance(item, NavSolution) and item.epoch_seq > self.nav_seq:
            self.nav_seq = item.epoch_seq

    def offer_ugv(self, item: object) -> None:
        if isinstance(item, EpochAck) and item.epoch_seq > self.ack_seq:
            self.ack_seq = item.epoch_seq
            self.ack_action = item.action

    def answered(self, k: int) -> bool:
        return self.nav_seq >= k and self.ack_seq >= k

    def missing(self, k: int) -> str:
        what = []
        if self.nav_seq < k:
            what.append("COOPNAV_NAV_SOLUTION on the UAV link")
        if self.ack_seq < k:
            what.append("COOPNAV_EPOCH_ACK on the UGV link")
        return " and ".join(what)
