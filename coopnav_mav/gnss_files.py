"""Reading GNSS orbit and observation files from disk (the I/O shell around the pure parsers
in :mod:`coopnav_mav.core.orbits` and :mod:`coopnav_mav.core.rinex_obs`).

Every loader raises ``ValueError("<path>: <one-line reason>")`` for unreadable or unknown
content and lets ``FileNotFoundError`` through unchanged, so a CLI can print either as is.
Gzip-compressed files (``.gz``) are read transparently; Unix ``compress`` (``.Z``) and
Hatanaka files are refused with a hint, as the standard library cannot read them.
"""

from __future__ import annotations

import gzip
from pathlib import Path

from coopnav_mav.core.orbits import (
    AlmanacOrbit,
    BroadcastEphemeris,
    OrbitSource,
    PreciseOrbit,
    nominal_for,
    parse_rinex_nav,
    parse_sem,
    parse_sp3,
    parse_yuma,
)
from coopnav_mav.core.rinex_obs import RinexObs, parse_rinex_obs

_MAX_BYTES = 200 * 1024 * 1024  # a day of 30 s multi-GNSS SP3 ~20 MB, of 30 s RINEX obs ~30 MB


def read_text(path: str | Path) -> str:
    """The file's text (gunzipped if needed); bytes that are not ASCII become U+FFFD so that
    a stray byte costs one field, not the whole file."""
    p = Path(path)
    with p.open("rb") as f:  # FileNotFoundError propagates
        head = f.read(2)
        f.seek(0)
        if head == b"\x1f\x8b":
            try:
                data = gzip.decompress(f.read())
            except (OSError, EOFError) as exc:
                raise ValueError(f"{p}: corrupt gzip data ({exc})") from exc
        elif head == b"\x1f\x9d":
            raise ValueError(f"{p}: Unix-compress (.Z) file; decompress it first (gzip -d)")
        else:
            data = f.read(_MAX_BYTES + 1)
    if len(data) > _MAX_BYTES:
        raise ValueError(
            f"{p}: larger than {_MAX_BYTES // 2**20} MB; not a GNSS orbit or observation file"
        )
    if b"\x00" in data[:4096]:
        raise ValueError(f"{p}: binary data, not a GNSS text file")
    return data.decode("ascii", errors="replace")


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def load_nav(
    path: str | Path, *, exclude_unhealthy: bool = True, apply_group_delay: bool = False
) -> BroadcastEphemeris:
    """Broadcast ephemeris from a RINEX 2/3 navigation file."""
    text = read_text(path)
    try:
        return parse_rinex_nav(
            text, exclude_unhealthy=exclude_unhealthy, apply_group_delay=apply_group_delay
        )
    except ValueError as exc:
        raise ValueError(f"{path}: {_one_line(exc)}") from exc


def load_obs(path: str | Path) -> RinexObs:
    """Observations from a RINEX 2.10/2.11 or 3.0x observation file (``.gz`` too)."""
    text = read_text(path)
    try:
        return parse_rinex_obs(text)
    except ValueError as exc:
        raise ValueError(f"{path}: {_one_line(exc)}") from exc


def load_sp3(path: str | Path, n_nodes: int = 10) -> PreciseOrbit:
    """Precise orbit from an SP3 (a-d) file."""
    text = read_text(path)
    try:
        return parse_sp3(text, n_nodes=n_nodes)
    except ValueError as exc:
        raise ValueError(f"{path}: {_one_line(exc)}") from exc


def _almanac_kind(text: str) -> str | None:
    low = text[:4000].lower()
    if "id:" in low and "eccentricity" in low:
        return "yuma"
    lines = [ln.split() for ln in text.splitlines()[:2]]
    if len(lines) == 2 and lines[0] and len(lines[1]) >= 2:
        try:
            int(lines[0][0])
            int(lines[1][0])
            float(lines[1][1])
            return "sem"
        except ValueError:
            return None
    return None


def load_almanac(path: str | Path, week_hint: float | None = None) -> AlmanacOrbit:
    """GPS almanac from a YUMA or SEM file (format detected from the content).
    ``week_hint``: reference ``t_gps_s`` resolving the 10-bit week number."""
    text = read_text(path)
    kind = _almanac_kind(text)
    try:
        if kind == "yuma":
            return parse_yuma(text, week_hint)
        if kind == "sem":
            return parse_sem(text, week_hint)
    except ValueError as exc:
        raise ValueError(f"{path}: {_one_line(exc)}") from exc
    raise ValueError(f"{path}: neither a YUMA nor a SEM almanac")


def load_orbit_source(spec: str | Path, week_hint: float | None = None) -> OrbitSource:
    """An orbit source from a CLI-style spec: a nominal constellation name (``gps``,
    ``gnss``, ``G,E``...) or a RINEX nav / SP3 / YUMA / SEM file, recognised by content."""
    p = Path(spec)
    if not p.exists() and isinstance(spec, str) and "/" not in spec and "." not in spec:
        try:
            return nominal_for(spec)
        except ValueError:
            pass
    text = read_text(p)
    first = text.splitlines()[0] if text.strip() else ""
    try:
        if "RINEX VERSION / TYPE" in first[60:]:
            return parse_rinex_nav(text)
        if first[:1] == "#" and first[1:2] in ("a", "b", "c", "d"):
            return parse_sp3(text)
        kind = _almanac_kind(text)
        if kind == "yuma":
            return parse_yuma(text, week_hint)
        if kind == "sem":
            return parse_sem(text, week_hint)
    except ValueError as exc:
        raise ValueError(f"{p}: {_one_line(exc)}") from exc
    raise ValueError(f"{p}: not a RINEX navigation, SP3, YUMA or SEM file")
