"""TOML tables -> frozen dataclasses: the one loader of coopnav's configuration files.

The companion's ``coopnav run --config FILE.toml`` (:class:`~coopnav_mav.core.companion.
CompanionConfig`: ``[nav]``, ``[planner]`` and the companion's own keys) and the simulator's
scenarios (``sitl_sim.scenario``) both go through :func:`from_dict`: each key of a table is
a field of the dataclass, its value checked against the field's annotation and converted
(a list becomes a tuple, an integer a float where a float is wanted), a nested table becomes
the nested dataclass, and the dataclass's own ``__post_init__`` checks run last.  Unknown
keys, wrong types and values the dataclass refuses are one-line :class:`ConfigError`\\ s
naming the key (``nav.imu.accel_vrw_mps_rthz: expected a number, got 'x'``).

Supported annotations: ``float``, ``int``, ``bool``, ``str``, unions with ``None``, fixed
and variadic ``tuple[...]``, nested dataclasses and ``np.ndarray`` (a list of numbers or of
lists of numbers).  A table for a nested dataclass may name a ``preset``
(``presets = {ImuSpec: IMU_PRESETS}``): the preset is the base its other keys replace.

Reading files is here, not in the core (:func:`read_toml`, :func:`load`); the core's
dataclasses only validate themselves.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

Presets = Mapping[type, Mapping[str, Any]]


class ConfigError(ValueError):
    """A configuration file or value the user got wrong (one-line message)."""


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def coerce(value: Any, tp: Any, where: str, presets: Presets | None = None) -> Any:
    """``value`` (from TOML or JSON) checked against the annotation ``tp`` and converted;
    :class:`ConfigError` naming ``where`` if it does not fit."""
    origin = typing.get_origin(tp)
    if origin in (types.UnionType, typing.Union):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return coerce(value, a, where, presets)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: bad value {value!r}")
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], f"{where}[{i}]", presets) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} items, got {len(value)}")
        return tuple(
            coerce(v, a, f"{where}[{i}]", presets)
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return from_dict(tp, value, where, presets=presets)
    if tp is np.ndarray:
        return _array(value, where)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{where}: unsupported field type {tp!r}")


def _array(value: Any, where: str) -> np.ndarray:
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{where}: expected a list of numbers, got {value!r}")
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected a list of numbers (or of equal lists)") from None
    if a.dtype == object or not np.all(np.isfinite(a)):
        raise ConfigError(f"{where}: expected finite numbers")
    return a


def from_dict(
    cls: type,
    data: Any,
    where: str = "",
    base: Any = None,
    presets: Presets | None = None,
) -> Any:
    """An instance of the dataclass ``cls`` from a TOML-shaped table: ``base`` (default: the
    class's defaults, or the table's ``preset``) with the table's keys replaced.

    A nested dataclass field starts from ``base``'s value of that field."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'the file'}: expected a table, got {data!r}")
    data = dict(data)
    table_presets = (presets or {}).get(cls)
    if "preset" in data and table_presets is not None:
        name = data.pop("preset")
        if name not in table_presets:
            raise ConfigError(
                f"{where or 'the file'}: unknown preset {name!r} "
                f"(choose from {', '.join(table_presets)})"
            )
        base = table_presets[name]
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        table = f" in [{where}]" if where else ""
        raise ConfigError(f"unknown key(s) {', '.join(unknown)}{table}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for k, v in data.items():
        key = f"{where}.{k}" if where else k
        tp = hints[k]
        if dataclasses.is_dataclass(tp) and isinstance(tp, type) and isinstance(v, dict):
            inner = getattr(base, k) if base is not None else None
            kwargs[k] = from_dict(tp, v, key, inner, presets)
        else:
            kwargs[k] = coerce(v, tp, key, presets)
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except (TypeError, ValueError) as exc:
        name = where or cls.__name__
        msg = _one_line(exc)  # a dataclass's own message may name itself already
        msg = msg[len(name) + 2 :] if msg.startswith(f"{name}: ") else msg
        raise ConfigError(f"{name}: {msg}") from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file (:class:`ConfigError` when it is missing, unreadable or not
    TOML)."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{path}: a directory, not a config file")
    if not p.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: bad TOML: {_one_line(exc)}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {_one_line(exc)}") from None


def load(cls: type, path: str | Path, base: Any = None, presets: Presets | None = None) -> Any:
    """:func:`from_dict` of a TOML file's tables (errors name the file)."""
    data = read_toml(path)
    try:
        return from_dict(cls, data, "", base, presets)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
