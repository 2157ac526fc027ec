"""A vehicle's mission over MAVLink's mission protocol <-> the core's
:class:`~coopnav_mav.core.types.Mission`.

The download (https://mavlink.io/en/services/mission.html): the client sends
MISSION_REQUEST_LIST, the vehicle answers MISSION_COUNT(n), the client asks for each item
in turn (MISSION_REQUEST_INT(seq)), the vehicle sends MISSION_ITEM_INT(seq), and the client
closes with MISSION_ACK.  Items, as ArduPilot and PX4 write a looping survey:

* ``MAV_CMD_DO_CHANGE_SPEED`` (178), ``param2`` the ground speed (m/s): the cruise speed;
* ``MAV_CMD_NAV_WAYPOINT`` (16) or ``MAV_CMD_NAV_LOITER_UNLIM`` (17) in
  ``MAV_FRAME_GLOBAL_INT`` (``x``/``y`` degE7, ``z`` the height: here WGS-84 ellipsoidal, as
  every height on the links, :mod:`.convert`): the waypoints;
* ``MAV_CMD_DO_JUMP`` (177) to the first waypoint with ``param2`` -1 (for ever): the
  mission repeats (cyclic).

:func:`mission_items` writes a mission as those items (the simulated UAV's answer);
:class:`MissionDownload` is the client: :meth:`~MissionDownload.request` starts it,
:meth:`~MissionDownload.on_message` takes the vehicle's answers and gives what to send back
and, once every item is in, the :class:`Mission`.  A passive one (never asked, as the log
replay has it) assembles the same from the frames it sees.  Items that make no mission
(unknown commands, other frames, bad coordinates) are skipped and counted.
"""

from __future__ import annotations

import math
from collections import Counter
from types import ModuleType

import numpy as np

from coopnav_mav.core.types import Mission
from coopnav_mav.link import convert as cv

CMD_WAYPOINT = 16
CMD_LOITER_UNLIM = 17
CMD_DO_JUMP = 177
CMD_DO_CHANGE_SPEED = 178
FRAME_GLOBAL_INT = cv.MAV_FRAME_GLOBAL_INT
MISSION_TYPE = 0  # MAV_MISSION_TYPE_MISSION
RETRY_S = 1.0
"""A request unanswered this long is sent again..."""
MAX_RETRIES = 5
"""...this many times, then the download gives up (the companion goes on without)."""


def mission_items(m: ModuleType, mission: Mission, target_system: int, target_component: int):
    """The MISSION_ITEM_INT messages of ``mission`` (module docstring), in order."""
    items = []

    def add(command, p1=0.0, p2=0.0, x=0, y=0, z=0.0, frame=2):  # 2: MAV_FRAME_MISSION
        items.append(
            m.MAVLink_mission_item_int_message(
                target_system, target_component, len(items), frame, command, 0, 1,
                float(p1), float(p2), 0.0, 0.0, int(x), int(y), float(z), MISSION_TYPE,
            )
        )  # fmt: skip

    if math.isfinite(mission.speed_mps):
        add(CMD_DO_CHANGE_SPEED, 1.0, mission.speed_mps, z=0.0)  # 1: ground speed
    first = len(items)
    wp = np.atleast_2d(mission.waypoints_ecef_m)
    cmd = CMD_LOITER_UNLIM if len(wp) == 1 and not mission.cyclic else CMD_WAYPOINT
    for lat, lon, h in (cv.lla_e7(p) for p in wp):
        add(cmd, x=lat, y=lon, z=h, frame=FRAME_GLOBAL_INT)
    if mission.cyclic:
        add(CMD_DO_JUMP, first, -1.0)
    return items


class MissionDownload:
    """The client of one vehicle's mission download (module docstring).

    ``request(now) -> [messages]`` starts it; ``on_message(msg, t_gps_s, now) -> ([messages
    to send], Mission | None)`` takes every message of the vehicle's link; ``tick(now) ->
    [messages]`` re-sends a request unanswered for ``RETRY_S``.  ``now`` is the caller's
    clock (seconds); a passive download (``active=False``) sends nothing and assembles what
    it sees.  ``counters``: ``mission_items_skipped``, ``mission_failed``."""

    def __init__(self, m: ModuleType, target_system: int, target_component: int = 1,
                 vehicle: str = "uav", *, active: bool = True):  # fmt: skip
        self.m = m
        self.target = (int(target_system), int(target_component))
        self.vehicle = vehicle
        self.active = active
        self.counters: Counter[str] = Counter()
        self.count: int | None = None
        self.items: dict[int, object] = {}
        self.mission: Mission | None = None
        self._pending = None  # the last request, for retries
        self._sent_at = 0.0
        self._tries = 0

    @property
    def done(self) -> bool:
        return self.mission is not None

    @property
    def started(self) -> bool:
        """Asked for (or seen) already."""
        return self._pending is not None or self.count is not None

    def request(self, now: float) -> list:
        self.count, self.items = None, {}
        msg = self.m.MAVLink_mission_request_list_message(*self.target, MISSION_TYPE)
        return self._send(msg, now)

    def _send(self, msg, now: float) -> list:
        if not self.active:
            return []
        self._pending, self._sent_at, self._tries = msg, now, 0
        return [msg]

    def tick(self, now: float) -> list:
        if self._pending is None or now - self._sent_at < RETRY_S:
            return []
        if self._tries >= MAX_RETRIES:
            self._pending = None
            self.counters["mission_failed"] += 1
            return []
        self._tries += 1
        self._sent_at = now
        return [self._pending]

    def on_message(self, msg, t_gps_s: float, now: float = 0.0) -> tuple[list, Mission | None]:
        get_type = getattr(msg, "get_type", None)
        if get_type is None or msg.get_srcSystem() != self.target[0]:
            return [], None
        kind = get_type()
        if getattr(msg, "mission_type", MISSION_TYPE) != MISSION_TYPE:
            return [], None
        if kind == "MISSION_COUNT":
            self.count, self.items = int(msg.count), {}
            return self._next(t_gps_s, now)
        if kind == "MISSION_ITEM_INT" and self.count is not None and 0 <= msg.seq < self.count:
            self.items[int(msg.seq)] = msg
            return self._next(t_gps_s, now)
        return [], None

    def _next(self, t_gps_s: float, now: float) -> tuple[list, Mission | None]:
        missing = [s for s in range(self.count) if s not in self.items]
        if missing:
            req = self.m.MAVLink_mission_request_int_message(*self.target, missing[0], MISSION_TYPE)
            return self._send(req, now), None
        self._pending = None
        ack = self.m.MAVLink_mission_ack_message(*self.target, 0, MISSION_TYPE)  # ACCEPTED
        self.mission = mission_from_items([self.items[s] for s in range(self.count)], t_gps_s,
                                          self.vehicle, self.counters)  # fmt: skip
        return ([ack] if self.active else []), self.mission


def mission_from_items(items, t_gps_s: float, vehicle: str = "uav",
                       counters: Counter | None = None) -> Mission | None:  # fmt: skip
    """The :class:`Mission` of a vehicle's items in order (module docstring); None when no
    waypoint survives."""
    c = counters if counters is not None else Counter()
    seq_to_wp: dict[int, int] = {}
    lla: list[tuple[int, int, float]] = []
    speed = math.nan
    cyclic = False
    for it in items:
        cmd = int(it.command)
        if cmd in (CMD_WAYPOINT, CMD_LOITER_UNLIM):
            ok = it.frame == FRAME_GLOBAL_INT and cv.lat_lon_e7_ok(it.x, it.y) and cv.alt_ok(it.z)
            if not ok:
                c["mission_items_skipped"] += 1
                continue
            seq_to_wp[int(it.seq)] = len(lla)
            lla.append((int(it.x), int(it.y), float(it.z)))
        elif cmd == CMD_DO_CHANGE_SPEED:
            if math.isfinite(it.param2) and it.param2 > 0:
                speed = float(it.param2)
        elif cmd == CMD_DO_JUMP:
            cyclic = seq_to_wp.get(int(round(it.param1))) == 0 and it.param2 < 0
        else:
            c["mission_items_skipped"] += 1
    if not lla:
        return None
    wps = np.array([cv.ecef_from_e7(lat, lon, h) for lat, lon, h in lla])
    return Mission(float(t_gps_s), vehicle, wps, speed, cyclic)
