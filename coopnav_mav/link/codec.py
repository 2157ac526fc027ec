"""MAVLink <-> coopnav dataclasses for one link: the facade over the codec's pieces.

* :mod:`~coopnav_mav.link.layouts` -- the table of messages and fields, and their structs;
* :mod:`~coopnav_mav.link.convert` -- stateless unit, time, position and id conversions and
  the value checks;
* :mod:`~coopnav_mav.link.encode` -- items -> payloads (the mapping table is there);
* :mod:`~coopnav_mav.link.decode` -- frames -> items, validated, rejections counted;
* :mod:`~coopnav_mav.link.session` -- the receive state between frames (IMU intervals,
  GNSS epoch assembly, boot-time offsets, the UGV's mode and target), with ``reset()``.

Frame-level rejections (CRC, signing, unknown ids) are counted by :mod:`framing` into the
same ``counters``.
"""

from __future__ import annotations

from collections import Counter
from types import ModuleType

from coopnav_mav.link import dialect as _dialect
from coopnav_mav.link.convert import gps_from_unix_us, unix_us_from_gps
from coopnav_mav.link.decode import Decoder
from coopnav_mav.link.encode import Encoder
from coopnav_mav.link.layouts import Layouts
from coopnav_mav.link.session import ReceiveSession

__all__ = ["Codec", "gps_from_unix_us", "rejections", "unix_us_from_gps"]

VEHICLE_OF_SYSID = {1: "uav", 2: "ugv", 3: "ugv2"}
"""The vehicles by MAVLink system id, as coopnav-sim numbers them (a second UGV: system 3)."""
TRAFFIC = ("tx_", "rx_")
NOT_REJECTIONS = frozenset({"v1", "peer_changed"})


def rejections(counters: Counter) -> dict[str, int]:
    """The counters of a link or a codec that count something dropped: all but traffic
    (``tx_*``, ``rx_*``) and :data:`NOT_REJECTIONS` -- the one definition the live app and
    the replay both report."""
    return {
        k: int(v)
        for k, v in counters.items()
        if v and not k.startswith(TRAFFIC) and k not in NOT_REJECTIONS
    }


class Codec:
    """Encoder, decoder and receive session of one link.

    ``vehicles`` maps MAVLink system ids to vehicle names.  ``imu_dt_s`` is the nominal IMU
    interval used for the first sample of a stream.  ``boot_t_gps_s`` is the GPS time at
    which this side's ``time_boot_ms`` is zero (for the messages we encode that carry it).
    ``counters`` collects every rejection (shared with the link's frame parser).

    ``decode(frame) -> list``, ``message(frame)``, ``encode(item) -> [(msgid, crc_extra,
    payload)]`` and ``encode_message(msg)`` are the encoder's and decoder's own methods;
    ``session`` is the :class:`ReceiveSession` (``reset()`` forgets it)."""

    def __init__(
        self,
        *,
        vehicles: dict[int, str] | None = None,
        imu_dt_s: float = 0.01,
        boot_t_gps_s: float = 0.0,
        counters: Counter | None = None,
        module: ModuleType | None = None,
    ):
        self.m = module if module is not None else _dialect.load()
        self.vehicles = dict(vehicles) if vehicles is not None else dict(VEHICLE_OF_SYSID)
        self.counters: Counter = Counter() if counters is None else counters
        self.crc_extra: dict[int, int] = {k: c.crc_extra for k, c in self.m.mavlink_map.items()}
        self.layouts = Layouts(self.m)
        self.session = ReceiveSession(imu_dt_s, self.counters)
        sysids = {v: k for k, v in self.vehicles.items()}
        self.encoder = Encoder(self.m, self.layouts, sysids, self.counters, boot_t_gps_s)
        self.decoder = Decoder(self.m, self.layouts, self.session, self.vehicles, self.counters)
        # bound methods, not wrappers: the hot path pays no extra call
        self.encode = self.encoder.encode
        self.encode_message = self.encoder.encode_message
        self.boot_ms = self.encoder.boot_ms
        self.decode = self.decoder.decode
        self.message = self.decoder.message
        self.vehicle = self.decoder.vehicle
        self.t_from_boot_ms = self.session.t_from_boot_ms

    @property
    def boot_t_gps_s(self) -> float:
        return self.encoder.boot_t_gps_s

    @boot_t_gps_s.setter
    def boot_t_gps_s(self, value: float) -> None:
        self.encoder.boot_t_gps_s = float(value)

    @property
    def home_h_m(self) -> float | None:
        """GLOBAL_POSITION_INT's ``relative_alt`` reference (ellipsoidal m), or None (0)."""
        return self.encoder.home_h_m

    @home_h_m.setter
    def home_h_m(self, value: float | None) -> None:
        self.encoder.home_h_m = value

    def reset(self) -> None:
        """Forget the receive state (after a reconnect; per file of a replay)."""
        self.session.reset()
