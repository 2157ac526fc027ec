"""The companion's UGV client: guided gotos and holds to an ArduPilot-Rover-like UGV.

:class:`PymavlinkUgvClient` speaks MAVLink through :class:`~coopnav_mav.link.transports.Link`:

* ``set_mode("GUIDED")`` -> COMMAND_LONG MAV_CMD_DO_SET_MODE (custom mode 15), waits for the
  COMMAND_ACK; ``arm()`` -> MAV_CMD_COMPONENT_ARM_DISARM;
* ``send(UgvGoto)`` -> SET_POSITION_TARGET_GLOBAL_INT (position only), then, with
  ``lockstep=True``, COOPNAV_EPOCH_ACK(GOTO) for the command's epoch;
* ``send(UgvHold)`` -> COOPNAV_EPOCH_ACK(HOLD) (the simulator's UGV stops; a real Rover
  ignores the unknown message, so ``stop_real=True`` also sends a target at its last
  reported position, which stops a real Rover the same way).

It decodes the UGV's telemetry into :class:`~coopnav_mav.core.types.VehicleState` (``state``)
and keeps the last STATUSTEXTs.  A MAVSDK backend with the same methods is
:class:`MavsdkUgvClient` (mavsdk >= 4, ``Action.goto_location``/``Action.hold``).
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

import numpy as np

from coopnav_mav.core import frames
from coopnav_mav.core.enums import UGV_MODES
from coopnav_mav.core.types import UgvGoto, UgvHold, VehicleState
from coopnav_mav.link.convert import geodetic, lla_e7, rover_mode
from coopnav_mav.link.framing import FrameBuilder, FrameParser
from coopnav_mav.link.messages import EpochAck
from coopnav_mav.link.transports import Link

COMMAND_TIMEOUT_S = 1.5
COMMAND_RETRIES = 2
MAV_RESULT_ACCEPTED = 0


class UgvCommandError(RuntimeError):
    """A command the UGV did not accept (or did not acknowledge)."""


class PymavlinkUgvClient:
    """Guided control of the UGV at ``target_sysid`` over one MAVLink link."""

    def __init__(
        self,
        link: Link | str,
        *,
        target_sysid: int = 2,
        target_compid: int = 1,
        sysid: int = 250,
        compid: int = 191,  # MAV_COMP_ID_ONBOARD_COMPUTER
        signing_key: bytes | str | None = None,
        lockstep: bool = False,
    ):
        self.link = link if isinstance(link, Link) else Link(
            link, sysid=sysid, compid=compid, signing_key=signing_key
        )  # fmt: skip
        self.m = self.link.codec.m
        self.target_sysid = target_sysid
        self.target_compid = target_compid
        self.lockstep = lockstep
        self.state: VehicleState | None = None
        self.mode: str | None = None
        self.armed: bool | None = None
        self.heartbeats = 0
        self.statustexts: deque[str] = deque(maxlen=50)
        self.acks: deque = deque(maxlen=50)
        self.other: deque = deque(maxlen=200)  # everything else received, for callers

    # ------------------------------------------------------------------ receiving
    def poll(self, timeout_s: float = 0.0) -> list:
        items = self.link.poll(timeout_s)
        for it in items:
            self._absorb(it)
        return items

    def _absorb(self, it: Any) -> None:
        if isinstance(it, VehicleState):
            self.state = it
            return
        get_type = getattr(it, "get_type", None)
        if get_type is None:
            self.other.append(it)
            return
        t = get_type()
        if it.get_srcSystem() != self.target_sysid:
            self.other.append(it)
        elif t == "HEARTBEAT":
            self.heartbeats += 1
            self.mode, self.armed = rover_mode(it.custom_mode, it.base_mode)
        elif t == "STATUSTEXT":
            text = it.text if isinstance(it.text, str) else it.text.decode(errors="replace")
            self.statustexts.append(text)
        elif t == "COMMAND_ACK":
            self.acks.append(it)
        else:
            self.other.append(it)

    def wait_heartbeat(self, timeout_s: float = 10.0) -> bool:
        """Wait for the UGV's heartbeat, sending ours so a ``udpin`` peer learns our address."""
        deadline = time.monotonic() + timeout_s
        next_hb = 0.0
        start = self.heartbeats
        while time.monotonic() < deadline:
            if time.monotonic() >= next_hb:
                self.send_heartbeat()
                next_hb = time.monotonic() + 0.5
            self.poll(0.05)
            if self.heartbeats > start:
                return True
        return False

    def wait_for(self, pred, timeout_s: float) -> bool:
        """Poll until ``pred(self)`` is true or ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll(0.05)
            if pred(self):
                return True
        return False

    # ------------------------------------------------------------------ sending
    def send_heartbeat(self) -> None:
        m = self.m
        self.link.send(
            m.MAVLink_heartbeat_message(
                m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE, 3
            )
        )

    def command_long(
        self, command: int, *params: float, timeout_s: float = COMMAND_TIMEOUT_S
    ) -> int:
        """Send a COMMAND_LONG (retrying with ``confirmation`` counting up) and return the
        MAV_RESULT of its COMMAND_ACK; :class:`UgvCommandError` if none arrives."""
        for confirmation in range(COMMAND_RETRIES + 1):
            self.send_command_long(command, *params, confirmation=confirmation)
            result = self._wait_ack(command, timeout_s)
            if result is not None:
                return result
        raise UgvCommandError(
            f"no COMMAND_ACK for command {command} from system {self.target_sysid}"
        )

    def send_command_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        """Send one COMMAND_LONG and return at once (the caller watches for its COMMAND_ACK:
        :meth:`command_long` waits for it; the companion app's loop must not)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.link.send(
            self.m.MAVLink_command_long_message(
                self.target_sysid, self.target_compid, command, confirmation & 0xFF, *p
            )
        )

    def set_mode_message_params(self, mode: str) -> tuple[int, float, float]:
        """``(command, param1, param2)`` of MAV_CMD_DO_SET_MODE to an ArduPilot Rover mode."""
        if mode not in UGV_MODES:
            raise ValueError(f"unknown Rover mode {mode!r} (choose from {', '.join(UGV_MODES)})")
        m = self.m
        return (
            m.MAV_CMD_DO_SET_MODE,
            float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float(UGV_MODES[mode]),
        )

    def command_int(self, command: int, frame: int, *params: float, x: int, y: int, z: float,
                    timeout_s: float = COMMAND_TIMEOUT_S) -> int:  # fmt: skip
        p = [float(v) for v in params] + [0.0] * (4 - len(params))
        for _ in range(COMMAND_RETRIES + 1):
            self.link.send(
                self.m.MAVLink_command_int_message(
                    self.target_sysid, self.target_compid, frame, command, 0, 0, *p, x, y, z
                )
            )
            result = self._wait_ack(command, timeout_s)
            if result is not None:
                return result
        raise UgvCommandError(
            f"no COMMAND_ACK for command {command} from system {self.target_sysid}"
        )

    def _wait_ack(self, command: int, timeout_s: float) -> int | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll(min(0.05, max(0.0, deadline - time.monotonic())))
            while self.acks:
                ack = self.acks.popleft()
                if ack.command == command:
                    return int(ack.result)
        return None

    def set_mode(self, mode: str, timeout_s: float = COMMAND_TIMEOUT_S) -> None:
        """MANUAL | HOLD | GUIDED via MAV_CMD_DO_SET_MODE with ArduPilot's custom modes."""
        r = self.command_long(*self.set_mode_message_params(mode), timeout_s=timeout_s)
        if r != MAV_RESULT_ACCEPTED:
            raise UgvCommandError(f"set_mode({mode}) refused: MAV_RESULT {r}")

    def arm(self, armed: bool = True, timeout_s: float = COMMAND_TIMEOUT_S) -> None:
        r = self.command_long(
            self.m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if armed else 0.0, timeout_s=timeout_s
        )
        if r != MAV_RESULT_ACCEPTED:
            raise UgvCommandError(f"{'arm' if armed else 'disarm'} refused: MAV_RESULT {r}")

    def reposition(self, target_pos_ecef_m) -> int:
        """MAV_CMD_DO_REPOSITION (COMMAND_INT, CHANGE_MODE flag), as MAVSDK's goto does."""
        lat_e7, lon_e7, h = lla_e7(np.asarray(target_pos_ecef_m, dtype=float))
        m = self.m
        return self.command_int(
            m.MAV_CMD_DO_REPOSITION, m.MAV_FRAME_GLOBAL, -1.0,
            m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0.0, math.nan, x=lat_e7, y=lon_e7, z=h,
        )  # fmt: skip

    def goto(self, cmd: UgvGoto) -> None:
        self.link.send(cmd)
        if self.lockstep:
            self.link.send(
                EpochAck(cmd.t_gps_s, cmd.epoch_seq, "goto", self.target_sysid, self.target_compid)
            )

    def hold(self, cmd: UgvHold, stop_real: bool = False) -> None:
        self.link.send(
            EpochAck(cmd.t_gps_s, cmd.epoch_seq, "hold", self.target_sysid, self.target_compid)
        )
        if stop_real and self.state is not None and np.all(np.isfinite(self.state.pos_ecef_m)):
            self.link.send(UgvGoto(cmd.t_gps_s, self.state.pos_ecef_m, cmd.epoch_seq))

    def send(self, cmd: UgvGoto | UgvHold) -> None:
        if isinstance(cmd, UgvGoto):
            self.goto(cmd)
        else:
            self.hold(cmd)

    def close(self) -> None:
        self.link.close()


class MavsdkUgvClient:
    """The same guided goto/hold through MAVSDK (mavsdk >= 4: ``Mavsdk``, ``Action``).

    ``url`` is a MAVSDK connection URL (``udpin://127.0.0.1:14540``,
    ``udpout://127.0.0.1:PORT``).  MAVSDK sends DO_SET_MODE(GUIDED) + DO_REPOSITION for
    ``goto`` and DO_SET_MODE(HOLD) for ``hold``; it has no lockstep acknowledgement."""

    def __init__(self, url: str, timeout_s: float = 10.0):
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.telemetry import Telemetry

        self._sdk = Mavsdk(
            Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        )
        self._sdk.add_any_connection(url)
        system = self._sdk.first_autopilot(timeout_s)
        if system is None:
            self._sdk.destroy()
            raise UgvCommandError(f"no autopilot found on {url} within {timeout_s:g} s")
        self.system = system
        self.action = Action(system)
        self.telemetry = Telemetry(system)

    def arm(self, armed: bool = True) -> None:
        (self.action.arm if armed else self.action.disarm)()

    def goto(self, cmd: UgvGoto) -> None:
        lat, lon, h = geodetic(np.asarray(cmd.target_pos_ecef_m, dtype=float))
        self.action.goto_location(math.degrees(lat), math.degrees(lon), h, math.nan)

    def hold(self, cmd: UgvHold) -> None:
        self.action.hold()

    def send(self, cmd: UgvGoto | UgvHold) -> None:
        self.goto(cmd) if isinstance(cmd, UgvGoto) else self.hold(cmd)

    def position_ecef_m(self) -> np.ndarray:
        p = self.telemetry.position()
        return frames.lla2ecef(math.radians(p.latitude_deg), math.radians(p.longitude_deg),
                               p.absolute_altitude_m)  # fmt: skip

    def close(self) -> None:
        self._sdk.destroy()


UgvClient = PymavlinkUgvClient


class MavsdkBridge:
    """MAVSDK 4 driving the UGV through one of our :class:`Link`\\ s (MAVSDK's ``raw://``
    connection), so that the app keeps one socket per vehicle: the UGV's telemetry is
    decoded by our codec as always, and MAVSDK's commands go out through our framing,
    signing and tlog.

    * :meth:`feed` hands MAVSDK every frame the UGV sent (signatures stripped: MAVSDK
      checks none; our link already has);
    * MAVSDK's outgoing bytes are queued from its thread and sent, re-framed by the link's
      :class:`~coopnav_mav.link.framing.FrameBuilder` (our sequence, our signature), by
      :meth:`pump`, which the owner calls from its loop (the link is not thread-safe);
    * :meth:`goto` and :meth:`arm` are MAVSDK's asynchronous actions
      (``goto_location`` is DO_SET_MODE GUIDED + DO_REPOSITION on ArduPilot); their
      outcomes land in :attr:`results` as ``(what, ok, text)``.

    MAVSDK speaks as the link's own system and component, so the UGV's COMMAND_ACKs are
    addressed to it.  Its log lines go to :attr:`log` instead of the terminal."""

    def __init__(self, link: Link):
        from mavsdk import Configuration, Mavsdk
        from mavsdk import logging as mavsdk_logging

        self.link = link
        self.log: deque[str] = deque(maxlen=50)
        mavsdk_logging.log_subscribe(self._on_log)
        self.sdk = Mavsdk(Configuration.create_manual(link.sysid, link.builder.compid, False))
        self.sdk.add_any_connection("raw://")
        self._out: deque[bytes] = deque()
        self.sdk.subscribe_raw_bytes_to_be_sent(self._out.append)
        self._parser = FrameParser(link.codec.crc_extra, counters=link.counters)
        self._plain = FrameBuilder(0, 0)
        self.action = None
        self.results: deque[tuple[str, bool, str]] = deque(maxlen=100)
        self.issued = 0  # actions sent (this thread) ...
        self.completed = 0  # ... and outcomes back (MAVSDK's thread): each has one writer

    def _on_log(self, level, message: str, _file, _line) -> bool:
        self.log.append(f"{level.name}: {message}")
        return True  # kept in self.log, not printed over the dashboard

    @property
    def busy(self) -> int:
        """Actions sent whose outcome has not come back."""
        return self.issued - self.completed

    @property
    def ready(self) -> bool:
        """MAVSDK has discovered the UGV's autopilot."""
        if self.action is None:
            from mavsdk.plugins.action import Action

            for system in self.sdk.get_systems():
                if system.has_autopilot():
                    self.action = Action(system)
                    break
        return self.action is not None

    def feed(self, frame) -> None:
        raw = frame.raw
        if frame.signed:  # rebuilt unsigned: same ids and sequence
            b = self._plain
            b.sysid, b.compid, b.seq = frame.sysid, frame.compid, frame.seq
            raw = b.build(frame.msgid, self.link.codec.crc_extra[frame.msgid], frame.payload)
        self.sdk.pass_received_raw_bytes(raw)

    def pump(self) -> int:
        """Send what MAVSDK queued; the number of frames sent."""
        n = 0
        crc = self.link.codec.crc_extra
        while self._out:
            for fr in self._parser.feed(self._out.popleft()):
                self.link.send_raw(self.link.builder.build(fr.msgid, crc[fr.msgid], fr.payload))
                n += 1
        return n

    def _done(self, what: str):
        from mavsdk.plugins.action import ActionResult

        def callback(result, _user_data) -> None:  # MAVSDK's thread: no shared writes
            self.completed += 1
            self.results.append((what, result == ActionResult.SUCCESS, str(result.name)))

        return callback

    def goto(self, target_pos_ecef_m, what: str = "goto") -> None:
        """``goto_location``; its outcome is named ``what`` in :attr:`results`."""
        lat, lon, h = geodetic(np.asarray(target_pos_ecef_m, dtype=float))
        self.issued += 1
        self.action.goto_location_async(
            math.degrees(lat), math.degrees(lon), h, math.nan, self._done(what)
        )

    def arm(self) -> None:
        self.issued += 1
        self.action.arm_async(self._done("arm"))

    def close(self) -> None:
        from mavsdk import logging as mavsdk_logging

        self.sdk.destroy()
        mavsdk_logging.log_unsubscribe()
