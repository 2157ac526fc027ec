"""GNSS time scales.

The core's one time variable is ``t_gps_s``: continuous seconds of GPS time since the GPS
epoch 1980-01-06T00:00:00 (no leap seconds).  Conversions to the other scales:

* GPS week / time of week:  ``t_gps_s = week * 604800 + tow_s``.
* UTC:      ``t_utc = t_gps - leap_s`` with ``leap_s`` from the IERS table below
  (18 s since 2017-01-01).
* UNIX:     ``t_unix = t_utc + GPS_EPOCH_UNIX_S`` (MAVLink's ``time_usec`` fields).
* BeiDou (BDT): ``t_bdt = t_gps - 14 s``; BDT week 0 starts 2006-01-01 (GPS week 1356).
* Galileo (GST) is aligned with GPS time (GST week = GPS week - 1024).
* GLONASS: ``t_glo = t_utc + 3 h`` (Moscow time).

Written by hand (astropy would do it) because the table is tiny and the core must stay
dependency-light and fast.
"""

from __future__ import annotations

import bisect
import datetime as _dt

import numpy as np

from coopnav_mav.core.constants import SECONDS_PER_WEEK

GPS_EPOCH = _dt.datetime(1980, 1, 6, tzinfo=_dt.UTC)
BDT_MINUS_GPS_S = -14.0
BDT_WEEK0_IN_GPS_WEEKS = 1356
GLONASS_MINUS_UTC_S = 3 * 3600.0
GPS_EPOCH_UNIX_S = 315964800.0
"""1980-01-06T00:00:00 UTC in UNIX seconds."""

# (UTC instant the new offset takes effect, GPS - UTC in seconds)
_LEAP_TABLE: tuple[tuple[_dt.datetime, int], ...] = tuple(
    (_dt.datetime(y, m, 1, tzinfo=_dt.UTC), n)
    for (y, m, n) in (
        (1981, 7, 1),
        (1982, 7, 2),
        (1983, 7, 3),
        (1985, 7, 4),
        (1988, 1, 5),
        (1990, 1, 6),
        (1991, 1, 7),
        (1992, 7, 8),
        (1993, 7, 9),
        (1994, 7, 10),
        (1996, 1, 11),
        (1997, 7, 12),
        (1999, 1, 13),
        (2006, 1, 14),
        (2009, 1, 15),
        (2012, 7, 16),
        (2015, 7, 17),
        (2017, 1, 18),
    )
)


def leap_seconds_at_utc(utc: _dt.datetime) -> int:
    """GPS - UTC in whole seconds at a UTC instant."""
    utc = _as_utc(utc)
    n = 0
    for start, value in _LEAP_TABLE:
        if utc >= start:
            n = value
    return n


# the table as GPS instants (a UTC start occurs `value` seconds later in GPS time), for a
# bisection: the codec converts every IMU sample's time, so this must be cheap
_LEAP_START_GPS_S = tuple((start - GPS_EPOCH).total_seconds() + n for start, n in _LEAP_TABLE)
_LEAP_VALUES = (0, *(n for _, n in _LEAP_TABLE))


def leap_seconds_at_gps(t_gps_s: float) -> int:
    """GPS - UTC in whole seconds at a GPS instant."""
    if t_gps_s >= _LEAP_START_GPS_S[-1]:  # now: the common case
        return _LEAP_VALUES[-1]
    return _LEAP_VALUES[bisect.bisect_right(_LEAP_START_GPS_S, t_gps_s)]


def _as_utc(d: _dt.datetime) -> _dt.datetime:
    if d.tzinfo is None:
        return d.replace(tzinfo=_dt.UTC)
    return d.astimezone(_dt.UTC)


def gps_s_from_datetime(d: _dt.datetime, scale: str = "gps") -> float:
    """Seconds of GPS time for a calendar instant given in ``scale`` ('gps' or 'utc').

    A naive datetime is read as being in ``scale``; an aware one is converted to UTC-like
    calendar fields first (its offset is honoured)."""
    d = _as_utc(d)
    t = (d - GPS_EPOCH).total_seconds()
    if scale == "utc":
        t += leap_seconds_at_utc(d)
    elif scale != "gps":
        raise ValueError(f"unknown time scale {scale!r} (use 'gps' or 'utc')")
    return t


def datetime_from_gps_s(t_gps_s: float, scale: str = "gps") -> _dt.datetime:
    """Calendar instant (aware, tz=UTC fields) of ``t_gps_s`` expressed in ``scale``."""
    t = float(t_gps_s)
    if scale == "utc":
        t -= leap_seconds_at_gps(t)
    elif scale != "gps":
        raise ValueError(f"unknown time scale {scale!r} (use 'gps' or 'utc')")
    return GPS_EPOCH + _dt.timedelta(seconds=t)


def gps_s_from_iso(text: str, scale: str = "utc") -> float:
    """Parse ISO 8601 (``2021-04-29T22:35:26``, optional ``Z`` or offset) in ``scale``."""
    s = text.strip()
    if s.endswith(("Z", "z")):
        s = s[:-1] + "+00:00"
    try:
        d = _dt.datetime.fromisoformat(s)
    except ValueError as exc:
        raise ValueError(f"not an ISO 8601 time: {text!r}") from exc
    return gps_s_from_datetime(d, scale)


def week_tow(t_gps_s: float | np.ndarray) -> tuple[np.ndarray | int, np.ndarray | float]:
    """GPS week number and time of week in seconds."""
    t = np.asarray(t_gps_s, dtype=float)
    week = np.floor(t / SECONDS_PER_WEEK)
    tow = t - week * SECONDS_PER_WEEK
    if t.ndim == 0:
        return int(week), float(tow)
    return week.astype(int), tow


def gps_s_from_week_tow(week: int | np.ndarray, tow_s: float | np.ndarray) -> float | np.ndarray:
    """Inverse of :func:`week_tow`."""
    return np.asarray(week, dtype=float) * SECONDS_PER_WEEK + np.asarray(tow_s, dtype=float)


def wrap_week_s(dt_s: float | np.ndarray) -> float | np.ndarray:
    """Fold a time difference into [-302400, 302400) s (IS-GPS-200 20.3.3.4.3.1 'tk' rule)."""
    return (np.asarray(dt_s, dtype=float) + 302400.0) % SECONDS_PER_WEEK - 302400.0
