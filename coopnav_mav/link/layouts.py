"""Message layouts: the one table of the messages the codec translates and the fields it
reads and writes, and their wire layout (struct format from the dialect).

:data:`FIELDS` names, per message, the fields in the order the translators use them; a
field whose wire unit is a scaled integer carries the unit (``lat[degE7]``), and loading
checks every unit against the dialect, so a scale the translators assume cannot differ
from the XML's.  Fields not named are zero when encoding.

Hot messages are packed and unpacked with the dialect's own ``struct`` layouts
(``MAVLink_*_message.unpacker``) and C-level ``itemgetter`` permutations rather than through
pymavlink message objects: that keeps the codec at pymavlink's speed while it also
validates and builds dataclasses.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Mapping
from operator import itemgetter
from types import ModuleType
from typing import Any

from coopnav_mav.link.convert import SCALE
from coopnav_mav.link.dialect import DialectError

FIELDS: Mapping[str, str] = {
    "HIL_SENSOR": "time_usec[us] xacc yacc zacc xgyro ygyro zgyro fields_updated",
    "ATTITUDE": "time_boot_ms[ms] roll pitch yaw rollspeed pitchspeed yawspeed",
    "COOPNAV_GNSS_EPOCH": "t_gps seq receiver count",
    "COOPNAV_GNSS_OBS": "t_gps seq receiver index count gnss_id sv_id flags pseudorange "
    "carrier_phase doppler cn0 wavelength sat_x sat_y sat_z sat_vx sat_vy sat_vz sat_clock "
    "flags_f2 pseudorange_f2 carrier_phase_f2 doppler_f2 cn0_f2 wavelength_f2",
    "GPS_RAW_INT": "time_usec[us] fix_type lat[degE7] lon[degE7] alt[mm] eph epv vel[cm/s] "
    "cog[cdeg] satellites_visible alt_ellipsoid[mm] h_acc[mm] v_acc[mm] vel_acc[mm/s]",
    "RANGING_BEACON": "time_usec[us] beacon_id range[mm] lat[degE7] lon[degE7] alt alt_type "
    "hacc_est[mm] vacc_est[mm] carrier_freq range_accuracy[mm] sequence status",
    "COOPNAV_UWB_SIGNAL": "time_usec[us] beacon_id sequence rx_power fp_power",
    "GLOBAL_POSITION_INT": "time_boot_ms[ms] lat[degE7] lon[degE7] alt[mm] relative_alt[mm] "
    "vx[cm/s] vy[cm/s] vz[cm/s] hdg[cdeg]",
    "POSITION_TARGET_GLOBAL_INT": "time_boot_ms[ms] coordinate_frame type_mask lat_int[degE7] "
    "lon_int[degE7] alt",
    "SET_POSITION_TARGET_GLOBAL_INT": "time_boot_ms[ms] target_system target_component "
    "coordinate_frame type_mask lat_int[degE7] lon_int[degE7] alt",
    "COOPNAV_TRUTH": "t_gps vehicle x y z vx vy vz q clock_bias clock_drift",
    "COOPNAV_NAV_SOLUTION": "t_gps epoch_seq x y z vx vy vz covariance clock_bias pdop_gnss "
    "pdop_aug uwb_residual uwb_test_ratio sats_used sats_gated health fix_state fixed_count "
    "fix_ratio baseline",
    "COOPNAV_PLANNER_STATUS": "t_gps epoch_seq strategy flags target_x target_y target_z "
    "keepout_radius predicted_pdop",
    "COOPNAV_EPOCH_ACK": "t_gps epoch_seq target_system target_component action",
    "COOPNAV_SIM_STATUS": "t_gps epoch_seq timeout clock state",
}
"""Message name -> its fields as the translators read and write them (arrays expanded in
place: ``q`` is four values, ``covariance`` six)."""

_FIELD = re.compile(r"^(\w+)(?:\[([^\]]+)\])?$")


class Layout:
    """Wire layout of one message and the fields of its :data:`FIELDS` entry:
    ``read(payload)`` gives those fields in table order (arrays expanded), ``write(values)``
    the ``(msgid, crc_extra, payload)`` of values given in that order."""

    __slots__ = ("name", "msgid", "crc_extra", "size", "names", "units", "_struct", "_pad",
                 "_get", "_perm", "_tail")  # fmt: skip

    def __init__(self, cls: type, spec: str):
        self.name: str = cls.msgname
        self.msgid: int = cls.id
        self.crc_extra: int = cls.crc_extra
        self._struct: struct.Struct = cls.unpacker
        self.size: int = cls.unpacker.size
        self._pad = bytes(self.size)
        self.names, self.units = _parse_spec(cls, spec)
        # flat struct positions of every field (an array is several values, a char[] one)
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        pos: dict[str, list[int]] = {}
        zeros: list[Any] = []
        for name, alen in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
            is_str = bool(alen) and types[name] == "char"
            n = 1 if is_str else alen or 1
            pos[name] = list(range(len(zeros), len(zeros) + n))
            zeros.extend([b""] if is_str else [0] * n)
        given = [p for n in self.names for p in pos[n]]
        if len(given) < 2:
            raise DialectError(f"{self.name}: a layout names at least two values")
        self._get = itemgetter(*given)
        # writing: the named values, extended by the zeros of the rest, put in struct order
        missing = [w for w in range(len(zeros)) if w not in given]
        where = {w: i for i, w in enumerate(given + missing)}
        self._perm = itemgetter(*(where[w] for w in range(len(zeros))))
        self._tail = tuple(zeros[w] for w in missing)

    def read(self, payload: bytes) -> tuple:
        """The table's fields of a payload, in table order."""
        if len(payload) != self.size:
            payload = self._fit(payload)
        return self._get(self._struct.unpack(payload))

    def _fit(self, payload: bytes) -> bytes:
        # MAVLink 2 drops trailing zero bytes (pad them back); extensions we do not read
        n = len(payload)
        return payload + self._pad[n:] if n < self.size else payload[: self.size]

    def write(self, vals: tuple) -> tuple[int, int, bytes]:
        """``(msgid, crc_extra, payload)`` of the table's fields given in table order."""
        return self.msgid, self.crc_extra, self._struct.pack(*self._perm(vals + self._tail))


def _parse_spec(cls: type, spec: str) -> tuple[tuple[str, ...], dict[str, str]]:
    """Field names and declared units of a :data:`FIELDS` entry, checked against the
    dialect: every field exists, and a field is marked with a unit exactly when the
    dialect gives it a scaled one (:data:`convert.SCALE`)."""
    names: list[str] = []
    units: dict[str, str] = {}
    wire_units = getattr(cls, "fieldunits_by_name", {})
    for tok in spec.split():
        m = _FIELD.match(tok)
        if m is None or m[1] not in cls.fieldnames:
            raise DialectError(f"{cls.msgname}: no field {tok!r} in the dialect")
        name, unit = m[1], m[2] or ""
        wire = wire_units.get(name, "")
        if unit != (wire if wire in SCALE else ""):
            raise DialectError(
                f"{cls.msgname}.{name}: the layout table says unit {unit or 'none'!r}, "
                f"the dialect {wire or 'none'!r}"
            )
        names.append(name)
        if unit:
            units[name] = unit
    return tuple(names), units


class Layouts:
    """The layouts of :data:`FIELDS` for one dialect module, by message name
    (``layouts.HIL_SENSOR``) and by id (``layouts.by_id``)."""

    def __init__(self, module: ModuleType, fields: Mapping[str, str] = FIELDS):
        self.by_id: dict[int, Layout] = {}
        for name, spec in fields.items():
            msgid = getattr(module, f"MAVLINK_MSG_ID_{name}", None)
            if msgid is None:
                raise DialectError(f"the dialect has no message {name}")
            lay = Layout(module.mavlink_map[msgid], spec)
            setattr(self, name, lay)
            self.by_id[msgid] = lay

    def __getattr__(self, name: str) -> Layout:  # typing aid; real ones are set in __init__
        raise AttributeError(f"no layout for message {name!r}")
