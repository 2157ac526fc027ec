"""The UGV's supervisor: steers an ArduPilot-Rover-like UGV while it is in GUIDED and
armed, and checks that its commands took.

Never blocks: commands go out, their COMMAND_ACKs come back through the app's loop
(:meth:`UgvSupervisor.on_message`), and :meth:`UgvSupervisor.tick` retries what was not
answered.

* The operator decides: by default the supervisor waits for the UGV to be put in GUIDED
  and armed (its status says "waiting for GUIDED + armed") and sends no mode or arming
  command.  With ``arm`` (``coopnav run --arm``) it requests them itself:
  MAV_CMD_DO_SET_MODE(GUIDED), then MAV_CMD_COMPONENT_ARM_DISARM.
* Every command follows one :class:`RetryPolicy`: the same command at most once every
  ``retry_s`` (1 s); unanswered after ``sends`` sends, or refused, it has failed and waits
  ``backoff_s`` doubling with each failure in a row; after ``give_up_after`` failures the
  supervisor gives up with one line naming the command and the UGV's reason (its last
  STATUSTEXT, e.g. "PreArm: ..."), and waits for the operator.  An accepted COMMAND_ACK
  is the UGV's word that the mode or arming changed (ArduPilot acknowledges
  MAV_RESULT_ACCEPTED only once it has), so the supervisor believes it until the next
  HEARTBEAT says otherwise: the command is not sent again while that heartbeat is on
  its way.
* Steering: each ``UgvGoto`` is a SET_POSITION_TARGET_GLOBAL_INT (pymavlink) or MAVSDK's
  ``goto_location`` (``--ugv-backend mavsdk``: DO_SET_MODE + DO_REPOSITION), sent only
  while the UGV is in GUIDED and armed; one planned while it is not is kept, the newest
  only, for when it is.  When the UGV comes back to GUIDED and armed after having left
  (its GCS failsafe holds it when our heartbeats stop, an operator took it over; Rover
  then stays in HOLD until told otherwise), the last waypoint is sent again at once:
  Rover cleared it.  A waypoint counts as confirmed when the UGV reports it back
  (POSITION_TARGET_GLOBAL_INT within :data:`TARGET_TOL_M` horizontally), unconfirmed
  when no report matched within :data:`CONFIRM_WITHIN_S` of GPS time (then it is sent
  again, at most once every ``retry_s``).
* Holds: in lockstep the epoch's COOPNAV_EPOCH_ACK(HOLD) stops the simulated UGV (the
  app sends it); in realtime a hold after a waypoint sends a target at the UGV's reported
  position, which stops a Rover where it is (HOLD mode would stop it too, and then the
  operator would have to take it out of HOLD again).
* ``keep_guided`` False (a parked UGV, a ranging anchor): nothing is ever sent to it.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.enums import UGV_BACKENDS as BACKENDS
from coopnav_mav.core.types import UgvGoto, UgvHold, VehicleState
from coopnav_mav.link.convert import rover_mode
from coopnav_mav.link.transports import Link
from coopnav_mav.link.ugv import MAV_RESULT_ACCEPTED, MavsdkBridge, PymavlinkUgvClient

TARGET_TOL_M = 0.1  # degE7 (~1 cm) and the UGV's own antenna height are well inside it
CONFIRM_WITHIN_S = 2.5
LINK_QUIET_S = 3.0  # no UGV HEARTBEAT for this long: do not command modes into the void
WAITING = "waiting for GUIDED + armed"


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    """How often one command may go out (module docstring); seconds of the loop's clock."""

    retry_s: float = 1.0
    sends: int = 3
    backoff_s: float = 2.0
    backoff_max_s: float = 30.0
    give_up_after: int = 4

    def __post_init__(self) -> None:
        if not (self.retry_s > 0 and self.sends >= 1 and self.backoff_s >= 0):
            raise ValueError("RetryPolicy: retry_s > 0, sends >= 1 and backoff_s >= 0")
        if self.backoff_max_s < self.backoff_s or self.give_up_after < 1:
            raise ValueError("RetryPolicy: backoff_max_s >= backoff_s and give_up_after >= 1")


@dataclass(slots=True)
class Command:
    """One command's sends and outcomes under a :class:`RetryPolicy`."""

    what: str  # what it does, for the give-up line ("switch the UGV to GUIDED")
    sends: int = 0  # sent since its last outcome (0: not waiting for an answer)
    last_sent_s: float = -math.inf
    not_before_s: float = -math.inf
    failures: int = 0  # in a row
    gave_up: bool = False
    total: int = 0  # every send

    def due(self, now_s: float) -> bool:
        """May it go now (first send, or a retry ``retry_s`` after the last)?"""
        return not self.gave_up and now_s >= self.not_before_s

    def sent(self, now_s: float, policy: RetryPolicy) -> int:
        """Note a send; returns its ``confirmation`` number (0 first, 1, 2 ... retries)."""
        self.sends += 1
        self.total += 1
        self.last_sent_s = now_s
        self.not_before_s = now_s + policy.retry_s
        return self.sends - 1

    @property
    def waiting(self) -> bool:
        return self.sends > 0

    def accepted(self, now_s: float, policy: RetryPolicy) -> None:
        self.sends = self.failures = 0
        self.not_before_s = now_s + policy.retry_s  # the heartbeat saying so is on its way

    def failed(self, now_s: float, policy: RetryPolicy) -> bool:
        """A refusal or no answer: back off; True when it gives up."""
        self.sends = 0
        self.failures += 1
        wait = min(policy.backoff_s * 2.0 ** (self.failures - 1), policy.backoff_max_s)
        self.not_before_s = now_s + wait
        self.gave_up = self.failures >= policy.give_up_after
        return self.gave_up

    def timed_out(self, now_s: float, policy: RetryPolicy) -> bool:
        return self.sends >= policy.sends and now_s - self.last_sent_s >= policy.retry_s

    def reset(self) -> None:
        """What it asked for happened (whoever did it): start afresh next time."""
        self.sends = self.failures = 0
        self.gave_up = False
        self.not_before_s = -math.inf


def horizontal_m(a_ecef_m: np.ndarray, b_ecef_m: np.ndarray) -> float:
    """Horizontal distance between two nearby ECEF points (m; the vertical at ``a``)."""
    d = np.asarray(a_ecef_m, float) - np.asarray(b_ecef_m, float)
    up = np.asarray(a_ecef_m, float) / np.linalg.norm(a_ecef_m)
    return float(np.linalg.norm(d - (d @ up) * up))


class UgvSupervisor:
    """See the module docstring.  ``link``: the UGV link; ``backend``: one of
    :data:`BACKENDS`; ``keep_guided``: steer the UGV (False: a parked UGV the companion
    never commands); ``arm``: request GUIDED and arming instead of waiting for the
    operator; ``policy``: how often commands may go out."""

    def __init__(
        self,
        link: Link,
        *,
        backend: str = "pymavlink",
        target_sysid: int = 2,
        target_compid: int = 1,
        keep_guided: bool = True,
        arm: bool = False,
        policy: RetryPolicy | None = None,
        ugv_state: Callable[[], VehicleState | None] | None = None,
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
        self.arm = arm
        self.policy = policy if policy is not None else RetryPolicy()
        self.mode: str | None = None
        self.armed: bool | None = None
        self.last_heartbeat_s = -math.inf
        # where the UGV says it is: read from its one owner (the companion), never copied
        self._ugv_state = ugv_state if ugv_state is not None else (lambda: None)
        self.counters: Counter[str] = Counter()
        self.texts: deque[str] = deque(maxlen=20)
        self.notices: deque[str] = deque(maxlen=20)  # one line each, for the operator
        self.last_goto: UgvGoto | None = None
        self.deferred_sent = 0  # waypoints held back while not ready, then sent
        self._deferred: UgvGoto | None = None
        self._moving = False
        self._cmds = {
            "GUIDED": Command("switch the UGV to GUIDED"),
            "arm": Command("arm the UGV"),
        }
        self._commanded: dict[int, str] = {}  # MAV_CMD -> which of _cmds it serves
        self._was_ready = False
        self._left_guided = False
        self._now = -math.inf
        self._last_resend_s = -math.inf
        self._reason = ""  # the UGV's last STATUSTEXT since a command went out
        self._unconfirmed: deque[tuple[np.ndarray, float]] = deque(maxlen=8)

    # ------------------------------------------------------------------ state
    @property
    def ready(self) -> bool:
        """GUIDED and armed, as the UGV last said (or acknowledged)."""
        return self.mode == "GUIDED" and bool(self.armed)

    @property
    def acks(self) -> int:
        return self.counters["acks"]

    @property
    def waypoints_sent(self) -> int:
        return self.counters["waypoints_sent"]

    @property
    def commands_sent(self) -> dict[str, int]:
        """Mode and arming commands sent, by what they request."""
        return {k: c.total for k, c in self._cmds.items()}

    def wait_reason(self) -> str | None:
        """Why the UGV is not being steered (None: it is, or it is not ours to steer)."""
        if not self.keep_guided or self.ready:
            return None
        if self.mode is None:
            return f"no UGV heartbeat yet: {WAITING}"
        base = f"UGV in {self.mode}{'' if self.armed else ', disarmed'}"
        if any(c.gave_up for c in self._cmds.values()):
            return f"{base}: {self.notices[-1] if self.notices else 'gave up'}"
        return f"{base}: {'requesting GUIDED + armed' if self.arm else WAITING}"

    # ------------------------------------------------------------------ input
    def on_frame(self, frame) -> None:
        """Every frame of the UGV link (MAVSDK sees them all)."""
        if self.bridge is not None:
            self.bridge.feed(frame)

    def on_message(self, msg, now_s: float) -> None:
        """A pymavlink message decoded from the UGV link."""
        if msg.get_srcSystem() != self.target_sysid:
            return
        self._now = now_s
        t = msg.get_type()
        if t == "HEARTBEAT":
            if msg.autopilot == self.m.MAV_AUTOPILOT_INVALID:
                return  # a companion or a GCS speaking as the UGV's system
            self._believe(*rover_mode(msg.custom_mode, msg.base_mode))
            self.last_heartbeat_s = now_s
        elif t == "COMMAND_ACK":
            if getattr(msg, "target_system", 0) not in (0, self.link.sysid):
                return
            ok = msg.result == MAV_RESULT_ACCEPTED
            self.counters["acks" if ok else "nacks"] += 1
            key = self._commanded.get(int(msg.command))
            if key is not None and self._cmds[key].waiting:
                self._outcome(key, ok, now_s, f"MAV_RESULT {msg.result}")
        elif t == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            text = text.rstrip("\x00")
            self.texts.append(text)
            self._reason = text
            if text.startswith("GCS Failsafe") and "Cleared" not in text:
                self.counters["failsafes"] += 1

    def _believe(self, mode: str, armed: bool) -> None:
        self.mode, self.armed = mode, armed
        if mode == "GUIDED":
            self._cmds["GUIDED"].reset()
        if armed:
            self._cmds["arm"].reset()

    def _outcome(self, key: str, ok: bool, now_s: float, fallback: str) -> None:
        cmd = self._cmds[key]
        if ok:
            cmd.accepted(now_s, self.policy)
            # ArduPilot acknowledges ACCEPTED once the change is made
            self.mode, self.armed = ("GUIDED", self.armed) if key == "GUIDED" else (self.mode, True)
            return
        reason = self._reason or fallback
        self.counters["refusals"] += 1
        self.texts.append(f"{cmd.what}: refused ({reason})")
        if cmd.failed(now_s, self.policy):
            self._give_up(cmd, reason)

    def _give_up(self, cmd: Command, reason: str) -> None:
        self.counters["gave_up"] += 1
        self.notices.append(
            f"gave up trying to {cmd.what} after {cmd.failures} failures ({reason}); "
            f"{WAITING} from the operator"
        )

    @property
    def state(self) -> VehicleState | None:
        """The UGV's last reported state, as its owner (the companion) holds it."""
        return self._ugv_state()

    def on_state(self, vs: VehicleState) -> None:
        """A report of the UGV's state arrived (its time): expire waypoints it never
        confirmed."""
        expired = False
        while self._unconfirmed and vs.t_gps_s - self._unconfirmed[0][1] > CONFIRM_WITHIN_S:
            self._unconfirmed.popleft()
            self.counters["target_unconfirmed"] += 1
            expired = True
        if (
            expired and not self._unconfirmed and self.last_goto is not None and self.ready
            and self._now - self._last_resend_s >= self.policy.retry_s
        ):  # fmt: skip
            self._last_resend_s = self._now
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
        """Retries, readiness, MAVSDK's queue (call every loop)."""
        self._now = now_s
        if self.bridge is not None:
            self._mavsdk_results(now_s)
        for cmd in self._cmds.values():
            if cmd.waiting and cmd.timed_out(now_s, self.policy):
                self.counters["command_timeouts"] += 1
                if cmd.failed(now_s, self.policy):
                    self._give_up(cmd, "no COMMAND_ACK")
        ready = self.ready
        if ready and not self._was_ready:
            if self._left_guided:
                self.counters["mode_restored"] += 1
            restored = self._left_guided  # Rover cleared its target when it left GUIDED
            if self._deferred is not None:  # the newest plan, held back while not ready
                if self._send_goto(self._deferred, resend=restored):
                    self.deferred_sent += 1
            elif restored and self.last_goto is not None:
                self._send_goto(self.last_goto, resend=True, new=False)
        if self.mode is not None and not ready and self._was_ready:
            self._left_guided = True
        self._was_ready = ready
        key = self._next_command(now_s)
        if key is not None:
            self._send_command(key, now_s)

    def _next_command(self, now_s: float) -> str | None:
        """The mode or arming command to send now, if any (with ``arm`` only).  pymavlink:
        GUIDED, then arming (a Rover armed in GUIDED without a target stays where it is);
        MAVSDK: arming, then ``goto_location``, which switches to GUIDED itself."""
        if not (self.arm and self.keep_guided) or self.ready or self.mode is None:
            return None
        if now_s - self.last_heartbeat_s > LINK_QUIET_S:
            return None
        b = self.bridge
        if b is None:
            key = "GUIDED" if self.mode != "GUIDED" else "arm"
        elif not b.ready or b.busy:
            return None
        else:
            key = "arm" if not self.armed else "GUIDED"
            if key == "GUIDED" and self._guided_target() is None:
                return None
        return key if self._cmds[key].due(now_s) else None

    def _send_command(self, key: str, now_s: float) -> None:
        cmd = self._cmds[key]
        if not cmd.waiting:
            self._reason = ""
        n = cmd.sent(now_s, self.policy)
        self.counters["mode_commands"] += 1
        if self.bridge is not None:
            self._mavsdk_command(key)
            return
        if key == "GUIDED":
            mav_cmd, *params = self.client.set_mode_message_params("GUIDED")
        else:
            mav_cmd, params = self.m.MAV_CMD_COMPONENT_ARM_DISARM, [1.0]
        self._commanded[int(mav_cmd)] = key
        self.client.send_command_long(int(mav_cmd), *params, confirmation=n)

    # ------------------------------------------------------------------ MAVSDK
    def _guided_target(self) -> np.ndarray | None:
        """Where MAVSDK's GUIDED request drives: the waypoint waiting to go, else the last
        one, else where the UGV says it is (it stops there)."""
        goto = self._deferred or self.last_goto
        if goto is not None:
            return np.asarray(goto.target_pos_ecef_m, float)
        here = None if self.state is None else np.asarray(self.state.pos_ecef_m, float)
        return here if here is not None and np.all(np.isfinite(here)) else None

    def _mavsdk_command(self, key: str) -> None:
        """MAVSDK has no mode command of its own for a Rover: GUIDED is what its
        ``goto_location`` switches to (:meth:`_guided_target`)."""
        if key == "arm":
            self.bridge.arm()
            return
        goto = self._deferred or self.last_goto
        self.bridge.goto(self._guided_target(), what="GUIDED")
        if goto is not None:  # it is on its way: not held back any more
            self._deferred = None
            self.last_goto = goto

    def _mavsdk_results(self, now_s: float) -> None:
        b = self.bridge
        b.pump()
        while b.results:
            what, ok, text = b.results.popleft()
            if not ok:
                self.counters["mavsdk_failed"] += 1
                self.texts.append(f"MAVSDK {what}: {text}")
            if what in self._cmds and self._cmds[what].waiting:
                self._outcome(what, ok, now_s, f"MAVSDK {text}")

    # ------------------------------------------------------------------ commands
    def command(self, cmd: UgvGoto | UgvHold, *, lockstep: bool) -> bool:
        """Send the companion's command for one epoch; True when a waypoint went out."""
        if not self.keep_guided:
            return False
        if isinstance(cmd, UgvGoto):
            if not self.ready:
                self.last_goto = self._deferred = cmd
                self.counters["waypoints_deferred"] += 1
                return False
            return self._send_goto(cmd)
        self._deferred = None  # the newest plan is to hold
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

    def lockstep_ack_ready(self, now_s: float) -> bool:
        """May the epoch's COOPNAV_EPOCH_ACK go now?  Not while a mode or arming command
        waits for its answer or is due (the simulated world then steps with the UGV in
        the state the companion asked for, whatever the wall clock did), nor while MAVSDK
        has an action in flight (its waypoint goes only after its DO_SET_MODE's ack)."""
        if self.bridge is not None and self.bridge.busy:
            return False
        if any(c.waiting for c in self._cmds.values()):
            return False
        return self._next_command(now_s) is None

    def send_heartbeat(self) -> None:
        self.client.send_heartbeat()

    def close(self) -> None:
        if self.bridge is not None:
            self.bridge.close()
