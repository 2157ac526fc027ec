"""The UGV's supervisor: keeps an ArduPilot-Rover-like UGV in GUIDED and armed, sends the
companion's commands, and checks that they took.

Never blocks: commands go out, their COMMAND_ACKs come back through the app's loop
(:meth:`UgvSupervisor.on_message`), and :meth:`UgvSupervisor.tick` retries what timed out.

* Mode and arming: while the companion plans, a UGV seen (HEARTBEAT) outside GUIDED gets
  MAV_CMD_DO_SET_MODE(GUIDED), then, disarmed, MAV_CMD_COMPONENT_ARM_DISARM; each is
  retried (``confirmation`` counting up) until acknowledged, and after a refusal or
  ``COMMAND_RETRIES + 1`` timeouts (the first send and its retries) it waits
  :data:`BACKOFF_S`.  When the UGV comes back
  to GUIDED and armed after having left (its GCS failsafe holds it when our heartbeats
  stop; Rover then stays in HOLD until told otherwise), the last waypoint is sent again
  at once: Rover cleared it.
* Waypoints: each ``UgvGoto`` is a SET_POSITION_TARGET_GLOBAL_INT (pymavlink) or MAVSDK's
  ``goto_location`` (``--ugv-backend mavsdk``: DO_SET_MODE + DO_REPOSITION); one sent
  while the UGV is known not to be ready is kept for when it is.  A waypoint counts as
  confirmed when the UGV reports it back (POSITION_TARGET_GLOBAL_INT within
  :data:`TARGET_TOL_M` horizontally), unconfirmed when no report matched within
  :data:`CONFIRM_WITHIN_S` of GPS time (then it is sent again).
* Holds: in lockstep the epoch's COOPNAV_EPOCH_ACK(HOLD) stops the simulated UGV (the
  app sends it); in realtime a hold after a waypoint sends a target at the UGV's reported
  position, which stops a Rover where it is (HOLD mode would stop it too, and then the
  supervisor would have to take it out of HOLD again).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.enums import UGV_BACKENDS as BACKENDS
from coopnav_mav.core.types import UgvGoto, UgvHold, VehicleState
from coopnav_mav.link.convert import rover_mode
from coopnav_mav.link.transports import Link
from coopnav_mav.link.ugv import (
    COMMAND_RETRIES,
    COMMAND_TIMEOUT_S,
    MAV_RESULT_ACCEPTED,
    MavsdkBridge,
    PymavlinkUgvClient,
)

BACKOFF_S = 3.0
TARGET_TOL_M = 0.1  # degE7 (~1 cm) and the UGV's own antenna height are well inside it
CONFIRM_WITHIN_S = 2.5
LINK_QUIET_S = 3.0  # no UGV HEARTBEAT for this long: do not command modes into the void


@dataclass(slots=True)
class _Pending:
    params: tuple[float, ...]
    sent_s: float
    tries: int = 1


def horizontal_m(a_ecef_m: np.ndarray, b_ecef_m: np.ndarray) -> float:
    """Horizontal distance between two nearby ECEF points (m; the vertical at ``a``)."""
    d = np.asarray(a_ecef_m, float) - np.asarray(b_ecef_m, float)
    up = np.asarray(a_ecef_m, float) / np.linalg.norm(a_ecef_m)
    return float(np.linalg.norm(d - (d @ up) * up))


class UgvSupervisor:
    """See the module docstring.  ``link``: the UGV link; ``backend``: one of
    :data:`BACKENDS`; ``keep_guided``: command GUIDED and arming (False for strategy
    ``none``, where the UGV is an anchor the companion leaves alone)."""

    def __init__(
        self,
        link: Link,
        *,
        backend: str = "pymavlink",
        target_sysid: int = 2,
        target_compid: int = 1,
        keep_guided: bool = True,
    ):
        if backend not in BACKENDS:
            raise ValueError(f"unknown UGV backend {backend!r} (choose from {', '.join(BACKENDS)})")
        self.link = link
        self.backend = backend
        self.client = PymavlinkUgvClient(link, target_sysid=target_sysid,
                                         target_compid=target_compid)  # fmt: skip
        self.bridge = MavsdkBridge(link) if backend == "mavsdk" else None
        self.m = link.codec.m
        self.target_sysid = target_sysid
        self.keep_guided = keep_guided
        self.mode: str | None = None
        self.armed: bool | None = None
        self.last_heartbeat_s = -math.inf
        self.state: VehicleState | None = None
        self.counters: Counter[str] = Counter()
        self.texts: deque[str] = deque(maxlen=20)
        self.last_goto: UgvGoto | None = None
        self._deferred: UgvGoto | None = None
        self._moving = False
        self._pending: dict[int, _Pending] = {}
        self._backoff_until = -math.inf
        self._was_ready = False
        self._left_guided = False
        self._unconfirmed: deque[tuple[np.ndarray, float]] = deque(maxlen=8)

    # ------------------------------------------------------------------ state
    @property
    def ready(self) -> bool:
        """GUIDED and armed, as the UGV last said (unknown counts as ready)."""
        return self.mode is None or (self.mode == "GUIDED" and bool(self.armed))

    @property
    def acks(self) -> int:
        return self.counters["acks"]

    @property
    def waypoints_sent(self) -> int:
        return self.counters["waypoints_sent"]

    # ------------------------------------------------------------------ input
    def on_frame(self, frame) -> None:
        """Every frame of the UGV link (MAVSDK sees them all)."""
        if self.bridge is not None:
            self.bridge.feed(frame)

    def on_message(self, msg, now_s: float) -> None:
        """A pymavlink message decoded from the UGV link."""
        if msg.get_srcSystem() != self.target_sysid:
            return
        t = msg.get_type()
        if t == "HEARTBEAT":
            if msg.autopilot == self.m.MAV_AUTOPILOT_INVALID:
                return  # a companion or a GCS speaking as the UGV's system
            self.mode, self.armed = rover_mode(msg.custom_mode, msg.base_mode)
            self.last_heartbeat_s = now_s
        elif t == "COMMAND_ACK":
            if getattr(msg, "target_system", 0) not in (0, self.link.sysid):
                return
            ok = msg.result == MAV_RESULT_ACCEPTED
            self.counters["acks" if ok else "nacks"] += 1
            if self._pending.pop(int(msg.command), None) is not None and not ok:
                self._backoff_until = now_s + BACKOFF_S
                self.texts.append(f"command {msg.command} refused (MAV_RESULT {msg.result})")
        elif t == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            text = text.rstrip("\x00")
            self.texts.append(text)
            if text.startswith("GCS Failsafe") and "Cleared" not in text:
                self.counters["failsafes"] += 1

    def on_state(self, vs: VehicleState) -> None:
        """The UGV's reported state: expire waypoints it never confirmed."""
        self.state = vs
        expired = False
        while self._unconfirmed and vs.t_gps_s - self._unconfirmed[0][1] > CONFIRM_WITHIN_S:
            self._unconfirmed.popleft()
            self.counters["target_unconfirmed"] += 1
            expired = True
        if expired and not self._unconfirmed and self.last_goto is not None and self.ready:
            self._send_goto(self.last_goto, resend=True, new=False, t_sent=vs.t_gps_s)

    def on_target_report(self, target_ecef_m: np.ndarray) -> None:
        """A POSITION_TARGET_GLOBAL_INT from the UGV: the target it drives to."""
        for i in range(len(self._unconfirmed) - 1, -1, -1):
            if horizontal_m(self._unconfirmed[i][0], target_ecef_m) <= TARGET_TOL_M:
                self.counters["target_confirmed"] += 1
                for _ in range(i + 1):  # it and every older one (superseded)
                    self._unconfirmed.popleft()
                return

    # ------------------------------------------------------------------ the loop
    def tick(self, now_s: float) -> None:
        """Retries, mode keeping, MAVSDK's queue (call every loop)."""
        if self.bridge is not None:
            self.bridge.pump()
            while self.bridge.results:
                what, ok, text = self.bridge.results.popleft()
                if not ok:
                    self.counters["mavsdk_failed"] += 1
                    self.texts.append(f"MAVSDK {what}: {text}")
        for cmd, p in list(self._pending.items()):
            if now_s - p.sent_s < COMMAND_TIMEOUT_S:
                continue
            if p.tries > COMMAND_RETRIES:
                del self._pending[cmd]
                self.counters["command_timeouts"] += 1
                self._backoff_until = now_s + BACKOFF_S
                continue
            self.client.send_command_long(cmd, *p.params, confirmation=p.tries)
            p.tries += 1
            p.sent_s = now_s
        ready = self.mode == "GUIDED" and bool(self.armed)
        if ready and not self._was_ready:
            if self._left_guided:
                self.counters["mode_restored"] += 1
            restored = self._left_guided  # Rover cleared its target when it left GUIDED
            if self._deferred is not None:  # the newest plan, held back while not ready
                self._send_goto(self._deferred, resend=restored)
            elif restored and self.last_goto is not None:
                self._send_goto(self.last_goto, resend=True, new=False)
        if self.mode is not None and not ready and self._was_ready:
            self._left_guided = True
        self._was_ready = ready
        if ready or not self.keep_guided or self.mode is None:
            return
        if now_s - self.last_heartbeat_s > LINK_QUIET_S or now_s < self._backoff_until:
            return
        if self.bridge is not None:
            self._mavsdk_keep(now_s)
            return
        if self.mode != "GUIDED":
            self._command(*self.client.set_mode_message_params("GUIDED"), now_s=now_s)
        elif not self.armed:
            self._command(self.m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, now_s=now_s)

    def _command(self, command: int, *params: float, now_s: float) -> None:
        if command in self._pending:
            return
        self.client.send_command_long(int(command), *params)
        self._pending[int(command)] = _Pending(tuple(params), now_s)
        self.counters["mode_commands"] += 1

    def _mavsdk_keep(self, now_s: float) -> None:
        b = self.bridge
        if not b.ready or b.busy:
            return
        if not self.armed:
            b.arm()
        elif self.last_goto is not None:  # goto_location sets GUIDED itself
            b.goto(self.last_goto.target_pos_ecef_m)
        else:
            return
        self.counters["mode_commands"] += 1
        self._backoff_until = now_s + COMMAND_TIMEOUT_S

    # ------------------------------------------------------------------ commands
    def command(self, cmd: UgvGoto | UgvHold, *, lockstep: bool) -> bool:
        """Send the companion's command for one epoch; True when a waypoint went out."""
        if isinstance(cmd, UgvGoto):
            if self.mode is not None and not self.ready:
                self.last_goto = self._deferred = cmd
                self.counters["waypoints_deferred"] += 1
                return False
            return self._send_goto(cmd)
        if not lockstep and self._moving and self.state is not None:
            here = self.state.pos_ecef_m
            if np.all(np.isfinite(here)):
                self._send_goto(UgvGoto(cmd.t_gps_s, here, cmd.epoch_seq), count=False)
                self.counters["stops"] += 1
        self._moving = False
        return False

    def _send_goto(
        self,
        cmd: UgvGoto,
        *,
        resend: bool = False,
        new: bool = True,
        count: bool = True,
        t_sent: float | None = None,
    ) -> bool:
        """Send a waypoint: ``new`` (never sent before) counts ``waypoints_sent``,
        ``resend`` (the target again after Rover dropped it) ``target_resent``; a stop is
        neither (``count`` False)."""
        self.last_goto = cmd
        if self.bridge is not None:
            if not self.bridge.ready:
                self._deferred = cmd
                return False
            self.bridge.goto(cmd.target_pos_ecef_m)
        else:
            self.link.send(cmd)
        self._deferred = None
        self._moving = count
        t = cmd.t_gps_s if t_sent is None else t_sent
        self._unconfirmed.append((np.asarray(cmd.target_pos_ecef_m, float), t))
        if resend and count:
            self.counters["target_resent"] += 1
        if new and count:
            self.counters["waypoints_sent"] += 1
        return True

    def lockstep_ack_ready(self) -> bool:
        """May the epoch's COOPNAV_EPOCH_ACK go now (after the waypoint, which MAVSDK
        sends only after its DO_SET_MODE was acknowledged)?"""
        return self.bridge is None or self.bridge.busy == 0

    def send_heartbeat(self) -> None:
        self.client.send_heartbeat()

    def close(self) -> None:
        if self.bridge is not None:
            self.bridge.close()
