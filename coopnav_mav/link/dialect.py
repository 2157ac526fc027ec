"""The coopnav MAVLink dialect: generate it with pymavlink's mavgen and load it by file path.

pymavlink has no public runtime XML loader, and writing into the installed package is not
ours to do, so ``dialect/coopnav.xml`` (which includes ``development.xml`` and through it
``common.xml``) is generated into a cache directory keyed by the SHA-256 of every XML in the
include closure and the pymavlink version: ``$XDG_CACHE_HOME/coopnav/dialects/<key>/``
(default ``~/.cache``; a per-user temp directory when neither is writable).  The generated
module is imported with importlib under a private name, never as ``pymavlink.dialects.*``,
so it cannot collide with the dialect ``mavutil`` picks by environment variable.

MAVLink 2 only: our message ids are above 255.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import io
import os
import py_compile
import re
import shutil
import sys
import tempfile
from pathlib import Path
from types import ModuleType

XML_PATH = Path(__file__).resolve().parent / "dialect" / "coopnav.xml"
DIALECT_NAME = "coopnav"
ID_RANGE = range(44400, 44500)
"""The message ids coopnav.xml may use (tests prove no shipped dialect uses them)."""

_INCLUDE_RE = re.compile(rb"<include>\s*([^<\s]+)\s*</include>")


class DialectError(RuntimeError):
    """The dialect could not be generated or loaded."""


def pymavlink_xml_dir() -> Path:
    """The directory of the MAVLink 2 XML definitions shipped inside pymavlink."""
    spec = importlib.util.find_spec("pymavlink")
    if spec is None or not spec.submodule_search_locations:
        raise DialectError("pymavlink is not installed")
    return Path(next(iter(spec.submodule_search_locations))) / "dialects" / "v20"


def _pymavlink_version() -> str:
    try:
        from importlib.metadata import version

        return version("pymavlink")
    except Exception:  # pragma: no cover - metadata missing in odd installs
        return "unknown"


def include_closure(xml_path: Path = XML_PATH) -> list[Path]:
    """``xml_path`` followed by every XML it includes, transitively (ours first, then
    pymavlink's), in a stable order."""
    search = (xml_path.parent, pymavlink_xml_dir())
    out: list[Path] = []
    todo = [xml_path]
    while todo:
        p = todo.pop(0)
        if p in out:
            continue
        out.append(p)
        for inc in _INCLUDE_RE.findall(p.read_bytes()):
            name = inc.decode()
            for d in search:
                cand = d / name
                if cand.is_file():
                    todo.append(cand)
                    break
            else:
                raise DialectError(f"{p.name}: included {name} not found")
    return out


def cache_key(xml_path: Path = XML_PATH) -> str:
    """SHA-256 over the include closure's names and bytes and the pymavlink version."""
    h = hashlib.sha256(_pymavlink_version().encode())
    for p in include_closure(xml_path):
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:24]


def cache_root() -> Path:
    """Where generated dialects live (first writable of XDG cache, ~/.cache, temp)."""
    candidates = []
    if os.environ.get("XDG_CACHE_HOME"):
        candidates.append(Path(os.environ["XDG_CACHE_HOME"]) / "coopnav")
    candidates.append(Path.home() / ".cache" / "coopnav")
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    candidates.append(Path(tempfile.gettempdir()) / f"coopnav-cache-{uid}")
    for c in candidates:
        try:
            (c / "dialects").mkdir(parents=True, exist_ok=True)
            probe = c / "dialects" / f".probe-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
            return c
        except OSError:
            continue
    raise DialectError("no writable cache directory for the generated dialect")


def generate(xml_path: Path, out_py: Path) -> None:
    """Run mavgen (MAVLink 2, Python 3, schema-validated) on ``xml_path`` into ``out_py``.

    The include closure is copied next to the XML first, because mavgen resolves includes
    relative to the including file."""
    from pymavlink.generator import mavgen

    with tempfile.TemporaryDirectory(prefix="coopnav-mavgen-") as tmp:
        for p in include_closure(xml_path):
            shutil.copyfile(p, Path(tmp) / p.name)
        opts = mavgen.Opts(
            str(Path(tmp) / f"{xml_path.stem}.py"), wire_protocol="2.0", language="Python3"
        )
        log = io.StringIO()
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                ok = mavgen.mavgen(opts, [str(Path(tmp) / xml_path.name)])
        except SystemExit:  # mavgen calls exit(1) on a validation error
            ok = False
        if not ok:
            tail = " ".join(log.getvalue().split()[-30:])
            raise DialectError(f"mavgen failed on {xml_path.name}: {tail}")
        out_py.parent.mkdir(parents=True, exist_ok=True)
        staged = out_py.with_name(f".{out_py.name}.{os.getpid()}")
        shutil.copyfile(Path(tmp) / f"{xml_path.stem}.py", staged)
        os.replace(staged, out_py)  # atomic: concurrent processes never see half a file


def generated_path(xml_path: Path = XML_PATH) -> Path:
    """Path of the generated module for the current XML (generating it if missing)."""
    out = cache_root() / "dialects" / cache_key(xml_path) / f"{xml_path.stem}.py"
    if not out.is_file():
        generate(xml_path, out)
    return out


@functools.cache
def _ensure_bytecode(path: Path) -> None:
    """Compile the generated module once into the cache (PEP 3147 ``__pycache__``), even
    where Python is told not to write bytecode: compiling its 1.9 MB of source at every
    start costs a third of a second and, through the compiler's peak, some 65 MB of
    resident memory in every process (the app's and the simulator's)."""
    pyc = Path(importlib.util.cache_from_source(str(path)))
    if pyc.is_file() and pyc.stat().st_mtime >= path.stat().st_mtime:
        return
    try:
        py_compile.compile(str(path), cfile=str(pyc), doraise=True)
    except (OSError, py_compile.PyCompileError):
        pass  # a read-only cache: the import compiles it, as before


def load(xml_path: Path = XML_PATH) -> ModuleType:
    """The generated dialect module (a pymavlink dialect: ``MAVLink``, ``MAVLink_*_message``,
    ``mavlink_map``, enums and ``MAVLINK_MSG_ID_*`` constants): one module per XML content
    in a process, so every codec shares its message classes."""
    return _import(generated_path(xml_path), xml_path.stem)


@functools.cache
def _import(path: Path, stem: str) -> ModuleType:
    """Import the generated module at ``path`` (keyed by the XML's content) once."""
    _ensure_bytecode(path)
    name = f"coopnav_mav.link._dialect_{stem}_{path.parent.name}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise DialectError(f"cannot import {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except Exception as exc:  # a corrupt cache file: the next load regenerates it
        sys.modules.pop(name, None)
        path.unlink(missing_ok=True)
        raise DialectError(f"generated dialect {path} failed to import: {exc}") from exc
    if getattr(mod, "WIRE_PROTOCOL_VERSION", None) != "2.0":
        raise DialectError(f"{path} is not a MAVLink 2 dialect")
    return mod


def message_ids(xml_path: Path) -> dict[int, str]:
    """``{id: name}`` of the messages defined directly in one XML file (no includes)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(xml_path).getroot()
    return {
        int(m.get("id")): m.get("name") for m in root.iter("message") if m.get("id") is not None
    }
