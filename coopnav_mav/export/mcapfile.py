"""The run as an MCAP file with Foxglove's schemas (Foxglove, PlotJuggler).

Written with the ``mcap`` package's writer, the messages encoded by ``foxglove-sdk``'s
schema classes (protobuf, the schema's own file descriptor set registered with each
channel), the rest as JSON channels with a JSON schema:

===================  ==================  =================================================
topic                schema              per epoch
===================  ==================  =================================================
``/uav/estimate``    foxglove.LocationFix  the companion's solution, its ENU covariance
``/uav/truth``       foxglove.LocationFix  the simulator's truth (when the run has it)
``/ugv/reported``    foxglove.LocationFix  the UGV's own reported position
``/ugv/truth``       foxglove.LocationFix  (when the run has it)
``/map``             foxglove.SceneUpdate  frame ``enu`` (the record's local frame, metres):
                                           the UAV, the UGV, the planner's target and the
                                           keep-out circle, replaced each epoch; the whole
                                           tracks once, at the first epoch
``/nav/innovations`` JSON                  UWB range, residual and test ratio; PDOPs;
                                           sigma and (with truth) error, ENU
``/nav/gating``      JSON                  satellites used and gated, the UWB range's fate,
                                           the health flags
``/planner``         JSON                  strategy, target, predicted PDOP, keep-out,
                                           the command sent
===================  ==================  =================================================

Log and publish times are the epoch's UTC instant in UNIX nanoseconds.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np

from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.gnss_time import GPS_EPOCH_UNIX_S, leap_seconds_at_gps
from coopnav_mav.core.runrecord import RunRecord
from coopnav_mav.export.tracks import Track

LIBRARY = "coopnav"
MAP_FRAME = "enu"
CIRCLE_POINTS = 72
COLOURS = {  # r, g, b
    "uav": (0.2, 0.4, 1.0),
    "ugv": (0.1, 0.7, 0.2),
    "target": (0.8, 0.2, 0.8),
    "keepout": (0.9, 0.2, 0.2),
}

JSON_SCHEMAS = {
    "/nav/innovations": {
        "title": "coopnav.Innovations",
        "type": "object",
        "properties": {
            "t_gps_s": {"type": "number"},
            "uwb_range_m": {"type": ["number", "null"]},
            "uwb_residual_m": {"type": ["number", "null"]},
            "uwb_test_ratio": {"type": ["number", "null"]},
            "pdop_gnss": {"type": ["number", "null"]},
            "pdop_aug": {"type": ["number", "null"]},
            "sigma_enu_m": {"type": "array", "items": {"type": ["number", "null"]}},
            "error_enu_m": {"type": ["array", "null"], "items": {"type": ["number", "null"]}},
        },
    },
    "/nav/gating": {
        "title": "coopnav.Gating",
        "type": "object",
        "properties": {
            "t_gps_s": {"type": "number"},
            "sats_used": {"type": "integer"},
            "sats_gated": {"type": "integer"},
            "uwb": {"type": "string"},
            "health": {"type": "array", "items": {"type": "string"}},
        },
    },
    "/planner": {
        "title": "coopnav.Planner",
        "type": "object",
        "properties": {
            "t_gps_s": {"type": "number"},
            "strategy": {"type": "string"},
            "target_enu_m": {"type": ["array", "null"]},
            "predicted_pdop": {"type": ["number", "null"]},
            "keepout_radius_m": {"type": ["number", "null"]},
            "keepout_active": {"type": "boolean"},
            "command": {"type": "string"},
            "goto_enu_m": {"type": ["array", "null"]},
        },
    },
}


def unix_ns(t_gps_s: float) -> int:
    """The UTC instant of a GPS time, UNIX nanoseconds (MCAP's log time)."""
    t = float(t_gps_s)
    return round((t - leap_seconds_at_gps(t) + GPS_EPOCH_UNIX_S) * 1e9)


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _vec(v) -> list | None:
    a = np.asarray(v, dtype=float)
    return None if not np.isfinite(a).any() else [_num(x) for x in a]


def _messages():
    with warnings.catch_warnings():  # foxglove-sdk names one module deprecated on import
        warnings.simplefilter("ignore", DeprecationWarning)
        from foxglove import messages
    return messages


class _Writer:
    """The mcap writer with one schema and channel per topic."""

    def __init__(self, fh):
        from mcap.writer import Writer

        self.w = Writer(fh)
        self.w.start(profile="", library=LIBRARY)
        self.channels: dict[str, int] = {}

    def channel(self, topic: str, cls=None) -> int:
        if topic not in self.channels:
            if cls is not None:
                sch = cls.get_schema()
                sid = self.w.register_schema(name=sch.name, encoding=sch.encoding, data=sch.data)
                enc = "protobuf"
            else:
                js = JSON_SCHEMAS[topic]
                sid = self.w.register_schema(name=js["title"], encoding="jsonschema",
                                             data=json.dumps(js).encode())  # fmt: skip
                enc = "json"
            self.channels[topic] = self.w.register_channel(topic=topic, message_encoding=enc,
                                                           schema_id=sid)  # fmt: skip
        return self.channels[topic]

    def add(self, topic: str, t_ns: int, msg=None, payload: dict | None = None) -> None:
        if msg is not None:
            cid, data = self.channel(topic, type(msg)), msg.encode()
        else:
            cid, data = self.channel(topic), json.dumps(payload, allow_nan=False).encode()
        self.w.add_message(channel_id=cid, log_time=t_ns, data=data, publish_time=t_ns)

    def finish(self) -> None:
        self.w.finish()


def _stamp(m, t_ns: int):
    return m.Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)


def _fixes(w: _Writer, m, tr: Track) -> None:
    kind = m.LocationFixPositionCovarianceType
    for i in range(tr.n):
        t_ns = unix_ns(tr.t_gps_s[i])
        cov = tr.cov_enu_m2[i] if tr.cov_enu_m2 is not None else None
        known = cov is not None and np.isfinite(cov).all()
        fix = m.LocationFix(
            timestamp=_stamp(m, t_ns), frame_id=f"{tr.name}_{tr.what}",
            latitude=float(tr.lat_deg[i]), longitude=float(tr.lon_deg[i]),
            altitude=float(tr.h_m[i]),
            position_covariance=[float(x) for x in cov.ravel()] if known else [0.0] * 9,
            position_covariance_type=kind.Known if known else kind.Unknown,
            color=m.Color(r=c[0], g=c[1], b=c[2], a=1.0 if tr.what != "truth" else 0.5)
            if (c := COLOURS.get(tr.name)) else None,
        )  # fmt: skip
        w.add(tr.topic, t_ns, msg=fix)


def _point(m, p) -> object:
    return m.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _colour(m, name: str, a: float = 1.0):
    r, g, b = COLOURS[name]
    return m.Color(r=r, g=g, b=b, a=a)


def _line(m, pts: np.ndarray, name: str, width: float = 0.5):
    return m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, thickness=width,
                           scale_invariant=False, points=[_point(m, p) for p in pts],
                           color=_colour(m, name))  # fmt: skip


def _sphere(m, p, name: str, size: float):
    pos = m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
    return m.SpherePrimitive(pose=m.Pose(position=pos,
                                         orientation=m.Quaternion(x=0, y=0, z=0, w=1)),
                             size=m.Vector3(x=size, y=size, z=size), color=_colour(m, name))  # fmt: skip


def _map(w: _Writer, m, rec: RunRecord) -> None:
    """The SceneUpdate of each epoch (module docstring)."""
    uav, ugv, tgt = rec.pos_enu_m, rec.ugv_pos_enu_m, rec.planner_target_enu_m
    th = np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS + 1)
    for k in range(rec.n_epochs):
        t_ns = unix_ns(rec.t_gps_s[k])
        stamp = _stamp(m, t_ns)
        ents: list = []

        def entity(eid: str, ents=ents, stamp=stamp, **prims):
            ents.append(m.SceneEntity(timestamp=stamp, frame_id=MAP_FRAME, id=eid, **prims))

        if k == 0:
            for name, arr in (("uav", uav), ("ugv", ugv)):
                ok = np.isfinite(arr).all(axis=1)
                if ok.sum() >= 2:
                    entity(f"{name}_track", lines=[_line(m, arr[ok], name, 0.3)])
        if np.isfinite(uav[k]).all():
            entity("uav", spheres=[_sphere(m, uav[k], "uav", 3.0)])
            r = rec.keepout_radius_m[k]
            if math.isfinite(r) and r > 0:
                ring = np.column_stack((uav[k, 0] + r * np.cos(th), uav[k, 1] + r * np.sin(th),
                                        np.zeros_like(th)))  # fmt: skip
                entity("keepout", lines=[_line(m, ring, "keepout", 0.4)])
        if np.isfinite(ugv[k]).all():
            entity("ugv", spheres=[_sphere(m, ugv[k], "ugv", 3.0)])
        if np.isfinite(tgt[k]).all():
            entity("target", spheres=[_sphere(m, tgt[k], "target", 2.0)])
        if ents:
            w.add("/map", t_ns, msg=m.SceneUpdate(entities=ents))


def _health(bits: int) -> list[str]:
    return [f.name.lower() for f in NavHealth if f.name and bits & f]


def _json_channels(w: _Writer, rec: RunRecord) -> None:
    err = rec.error_enu_m
    sig = rec.sigma_enu_m
    for k in range(rec.n_epochs):
        t = float(rec.t_gps_s[k])
        t_ns = unix_ns(t)
        h = int(rec.health[k])
        w.add("/nav/innovations", t_ns, payload={
            "t_gps_s": t, "uwb_range_m": _num(rec.uwb_range_m[k]),
            "uwb_residual_m": _num(rec.uwb_residual_m[k]),
            "uwb_test_ratio": _num(rec.uwb_test_ratio[k]),
            "pdop_gnss": _num(rec.pdop_gnss[k]), "pdop_aug": _num(rec.pdop_aug[k]),
            "sigma_enu_m": _vec(sig[k]), "error_enu_m": _vec(err[k]),
        })  # fmt: skip
        uwb = ("used" if h & NavHealth.UWB_USED else "rejected" if h & NavHealth.UWB_REJECTED
               else "none")  # fmt: skip
        w.add("/nav/gating", t_ns, payload={
            "t_gps_s": t, "sats_used": int(rec.num_sats_used[k]),
            "sats_gated": int(rec.num_sats_gated[k]), "uwb": uwb, "health": _health(h),
        })  # fmt: skip
        goto = rec.ugv_goto_enu_m[k]
        command = "goto" if np.isfinite(goto).all() else "hold" if rec.ugv_hold[k] else "none"
        w.add("/planner", t_ns, payload={
            "t_gps_s": t, "strategy": rec.strategy or "none",
            "target_enu_m": _vec(rec.planner_target_enu_m[k]),
            "predicted_pdop": _num(rec.predicted_pdop[k]),
            "keepout_radius_m": _num(rec.keepout_radius_m[k]),
            "keepout_active": bool(rec.keepout_active[k]), "command": command,
            "goto_enu_m": _vec(goto),
        })  # fmt: skip


def write_mcap(rec: RunRecord, tracks: list[Track], path: str) -> str:
    """``path`` (module docstring); the path."""
    m = _messages()
    with open(path, "wb") as fh:
        w = _Writer(fh)
        for tr in tracks:
            _fixes(w, m, tr)
        _map(w, m, rec)
        _json_channels(w, rec)
        w.finish()
    return path
