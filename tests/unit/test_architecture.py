"""The house rules, checked on the source: who may import whom, a pure core, no global
state changed at import, and a package layout with no generic top-level name.

* The flight path (``coopnav_mav``: core, link, ui, the CLI) never imports the simulator
  (``sitl_sim``) or the tools (``coopnav_tools``, the ``tools/`` folder); the CLI reaches a
  tool only through ``coopnav_mav.cli.TOOL_COMMANDS`` when its subcommand is invoked.
* Only ``coopnav_mav/link`` imports pymavlink or mavsdk (``sitl_sim`` and the tools use them
  through ``coopnav_mav.link``).
* ``coopnav_mav/core`` imports no I/O library, no clock, nothing above it; opens no file.
* One epoch driver: only the feed's assembler (``core/epochs.py``) makes an ``EpochEnd``
  and only the companion tells its navigator an epoch ended; every other module (the
  app, the replay, the experiments, the bench, the tests) pushes events into the feed.
  Nothing outside the core imports the navigator or its parts (but their configuration)
  or calls their inputs: no experiment drives the filter by hand.
* The navigator never sees the simulator's truth: the filter's modules (``core/nav``,
  ``core/navigator.py``, ``core/models``) name no ``Truth``; the companion drops it.
* No module changes ``os.environ`` when it is imported.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "coopnav_mav" / "core"
LINK = REPO / "coopnav_mav" / "link"
# folder -> the name it is imported under
PACKAGES = {"coopnav_mav": "coopnav_mav", "sitl_sim": "sitl_sim", "tools": "coopnav_tools"}
TOOLS_NAMES = ("coopnav_tools", "tools")  # "tools" is what a stale import would say

FORBIDDEN_MODULES = {
    "pymavlink",
    "mavsdk",
    "rich",
    "socket",
    "asyncio",
    "time",
    "selectors",
    "threading",
    "subprocess",
    "sitl_sim",
    "matplotlib",
    *TOOLS_NAMES,
}
FORBIDDEN_PREFIXES = ("coopnav_mav.link", "coopnav_mav.ui", "coopnav_mav.cli")
FORBIDDEN_CALLS = {"open", "input", "print"}
CLOCK_ATTRS = {"now", "utcnow", "today"}  # datetime.now(), date.today(): the time of day


def _files(folder: Path) -> list[Path]:
    files = sorted(folder.rglob("*.py"))
    assert files, f"no modules found under {folder}"
    return files


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = [PACKAGES.get(rel.parts[0], rel.parts[0]), *rel.parts[1:]]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, names: bool = False) -> list[tuple[int, str]]:
    """Every module ``path`` imports (relative imports resolved), with its line, including
    ``importlib.import_module("name")`` / ``__import__("name")`` with a literal name;
    ``names``: ``from m import a`` as ``m.a`` (what it binds: a submodule or a name of m)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = _module_name(path).rsplit(".", 1)[0] if path.name != "__init__.py" else None
    return _imports_of(tree, package or _module_name(path), names)


def _imports_of(tree: ast.AST, package: str, names: bool = False) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            if names:
                out += [(node.lineno, f"{name}.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, name))
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if fname in {"import_module", "__import__"} and isinstance(node.args[0].value, str):
                out.append((node.lineno, node.args[0].value))
    return out


def _offenders(paths, is_bad) -> list[str]:
    return [
        f"{p.relative_to(REPO)}:{line}: import {name}"
        for p in paths
        for line, name in _imports(p)
        if is_bad(name)
    ]


def _top(name: str) -> str:
    return name.split(".")[0]


# ----------------------------------------------------------------------------- the core


def test_core_imports_nothing_impure():
    bad = _offenders(
        _files(CORE),
        lambda n: _top(n) in FORBIDDEN_MODULES or n.startswith(FORBIDDEN_PREFIXES),
    )
    assert not bad, bad


def test_core_does_no_file_io_or_printing_and_reads_no_clock():
    bad = []
    for path in _files(CORE):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                if node.func.id in FORBIDDEN_CALLS:
                    bad.append(f"{path.relative_to(CORE)}:{node.lineno}: {node.func.id}()")
            if isinstance(node, ast.Attribute) and node.attr in CLOCK_ATTRS:
                bad.append(f"{path.relative_to(CORE)}:{node.lineno}: .{node.attr}")
    assert not bad, bad


# ------------------------------------------------------------------ one epoch driver

EPOCH_MAKER = CORE / "epochs.py"
EPOCH_TELLER = CORE / "companion.py"
EPOCH_TESTS = (REPO / "tests" / "unit" / "test_epochs.py",)  # the assembler's own tests


def _calls(path: Path, names: set[str]) -> list[tuple[int, str]]:
    """``(line, name)`` of every call of a function or method called one of ``names``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name in names:
                out.append((node.lineno, name))
    return out


def _everywhere() -> list[Path]:
    return [p for folder in (*PACKAGES, "tests") for p in _files(REPO / folder)]


def test_only_the_feed_decides_where_an_epoch_ends():
    bad = []
    for path in _everywhere():
        for line, name in _calls(path, {"EpochEnd", "on_epoch_end", "epoch_ends"}):
            if name == "EpochEnd" and path in (EPOCH_MAKER, *EPOCH_TESTS):
                continue
            if name == "on_epoch_end" and path == EPOCH_TELLER:
                continue
            bad.append(f"{path.relative_to(REPO)}:{line}: {name}()")
    assert not bad, bad


def test_the_epoch_rule_scan_sees_each_form(tmp_path):
    f = tmp_path / "x.py"
    f.write_text(
        "a.step(EpochEnd(t, k))\nnav.on_epoch_end(t)\nfor _ in epoch_ends(nav, ev): pass\n"
    )
    assert sorted(_calls(f, {"EpochEnd", "on_epoch_end", "epoch_ends"})) == [
        (1, "EpochEnd"), (2, "on_epoch_end"), (3, "epoch_ends")
    ]  # fmt: skip


FILTER = ("coopnav_mav.core.navigator", "coopnav_mav.core.nav")
FILTER_CONFIG = "coopnav_mav.core.nav.config"  # what a driver may import of the filter
FILTER_CALLS = {"fuse", "close_instant", "propagate_to", "feedback", "on_event", "on_imu",
                "on_gnss_epoch", "on_uwb_range", "on_fix", "on_attitude", "on_epoch_end"}  # fmt: skip
"""The navigator's and its parts' inputs: called only by the companion (and the parts)."""


def _is_filter(name: str) -> bool:
    inside = any(name == f or name.startswith(f + ".") for f in FILTER)
    return inside and not (name == FILTER_CONFIG or name.startswith(FILTER_CONFIG + "."))


def _filter_use(tree: ast.AST, package: str) -> list[tuple[int, str]]:
    """``(line, what)``: each import of the filter's modules but its configuration, each
    call of its inputs (:data:`FILTER_CALLS`)."""
    bad = [(line, f"import {n}") for line, n in _imports_of(tree, package, True) if _is_filter(n)]
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name in FILTER_CALLS:
                bad.append((node.lineno, f"{name}()"))
    return bad


def test_nothing_outside_the_core_drives_the_navigator():
    """The app, the link, the CLI, the simulator and the tools (the experiments among them)
    reach the navigator only through the feed: they import of the filter only its
    configuration and call none of its inputs; a driver pushes events into a
    ``CompanionFeed``, whose companion alone steps the navigator (the tests of the parts
    call them, and are not scanned)."""
    bad = []
    for path in _files(REPO / "coopnav_mav") + _files(REPO / "sitl_sim") + _files(REPO / "tools"):
        if path.is_relative_to(CORE):
            continue
        package = _module_name(path).rsplit(".", 1)[0]
        tree = ast.parse(path.read_text(), filename=str(path))
        bad += [
            f"{path.relative_to(REPO)}:{line}: {what}" for line, what in _filter_use(tree, package)
        ]
    assert not bad, bad


def test_the_navigator_scan_sees_each_form():
    src = """
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.nav import config
from coopnav_mav.core.nav.hypotheses import Hypothesis
from coopnav_mav.core.nav import uwb
import coopnav_mav.core.navigator
from coopnav_mav.core import navigator
from ..core.nav.state import FilterState
Hypothesis(fs, None, u).fuse(r)
fs.propagate_to(t)
companion.nav.on_event(ev)
"""
    got = _filter_use(ast.parse(src), "coopnav_mav.app")
    assert sorted(got) == [
        (4, "import coopnav_mav.core.nav.hypotheses.Hypothesis"),
        (5, "import coopnav_mav.core.nav.uwb"),
        (6, "import coopnav_mav.core.navigator"),
        (7, "import coopnav_mav.core.navigator"),
        (8, "import coopnav_mav.core.nav.state.FilterState"),
        (9, "fuse()"),
        (10, "propagate_to()"),
        (11, "on_event()"),
    ]


def test_the_filter_never_names_the_truth():
    filt = [*_files(CORE / "nav"), *_files(CORE / "models"), CORE / "navigator.py"]
    bad = []
    for path in filt:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Name | ast.alias | ast.Attribute):
                name = getattr(node, "id", None) or getattr(node, "name", None)
                name = name or getattr(node, "attr", None)
                if name == "Truth" or (isinstance(name, str) and "truth" in name.lower()):
                    bad.append(f"{path.relative_to(REPO)}:{getattr(node, 'lineno', '?')}: {name}")
    assert not bad, bad


# ------------------------------------------------------------------- who imports whom


def test_flight_path_never_imports_the_simulator_or_the_tools():
    """Static: no module of coopnav_mav imports sitl_sim or the tools package, in any form
    (top-level, inside a function, relative, importlib with a literal name)."""
    bad = _offenders(_files(REPO / "coopnav_mav"), lambda n: _top(n) in {"sitl_sim", *TOOLS_NAMES})
    assert not bad, bad


def _child_process_modules(tree: ast.AST) -> set[int]:
    """Ids of the string constants that follow ``"-m"`` in a list literal: the module a
    child process runs (``coopnav demo`` starts ``python -m sitl_sim``, never importing it)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.List):
            for a, b in zip(node.elts, node.elts[1:], strict=False):
                if isinstance(a, ast.Constant) and a.value == "-m" and isinstance(b, ast.Constant):
                    out.add(id(b))
    return out


def test_the_tools_are_reached_only_through_the_cli_table():
    """The one place coopnav_mav names a tools module is ``cli.TOOL_COMMANDS``; each entry
    names a module of the tools package that has ``main`` (checked without importing it).
    The simulator is named only as a child process's ``-m`` module."""
    dotted = re.compile(r"^(coopnav_tools|tools|sitl_sim)(\.\w+)*$")
    mentions = []
    for path in _files(REPO / "coopnav_mav"):
        tree = ast.parse(path.read_text())
        children = _child_process_modules(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                if node.value == "sitl_sim" and id(node) in children:
                    continue
                if dotted.match(node.value):
                    mentions.append((path.relative_to(REPO).as_posix(), node.value))
    from coopnav_mav.cli import TOOL_COMMANDS

    table = {module for module, _help in TOOL_COMMANDS.values()}
    assert mentions and all(p == "coopnav_mav/cli.py" and v in table for p, v in mentions)
    for module in table:
        assert module.startswith("coopnav_tools."), module
        src = REPO / "tools" / (module.split(".", 1)[1].replace(".", "/") + ".py")
        funcs = {n.name for n in ast.parse(src.read_text()).body if isinstance(n, ast.FunctionDef)}
        assert "main" in funcs, f"{src.relative_to(REPO)} has no main(argv)"


@pytest.mark.integration
def test_importing_the_application_loads_neither_simulator_nor_tools():
    """Dynamic, in a fresh interpreter: import coopnav_mav.cli and build its parser, then
    import every other coopnav_mav module; sys.modules holds no sitl_sim, no tools."""
    script = """
import importlib, json, pkgutil, sys
import coopnav_mav, coopnav_mav.cli
coopnav_mav.cli.build_parser()
def foreign():
    return sorted(m for m in sys.modules if m.split(".")[0] in {"sitl_sim", "coopnav_tools", "tools"})
after_cli = foreign()
names = [m.name for m in pkgutil.walk_packages(coopnav_mav.__path__, "coopnav_mav.")
         if not m.name.endswith("__main__")]
for name in names:
    importlib.import_module(name)
print(json.dumps({"after_cli": after_cli, "after_all": foreign(), "imported": names}))
"""
    r = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["after_cli"] == [] and got["after_all"] == [], got
    assert {"coopnav_mav.core.navigator", "coopnav_mav.link.codec", "coopnav_mav.sky"} <= set(
        got["imported"]
    )


def test_only_the_link_imports_pymavlink_or_mavsdk():
    paths = [p for folder in PACKAGES for p in _files(REPO / folder) if not p.is_relative_to(LINK)]
    bad = _offenders(paths, lambda n: _top(n) in {"pymavlink", "mavsdk"})
    assert not bad, bad


def test_nothing_imports_the_tools_under_a_generic_name():
    """``tools`` is only a folder; the package is ``coopnav_tools`` everywhere."""
    paths = [p for folder in (*PACKAGES, "tests") for p in _files(REPO / folder)]
    bad = _offenders(paths, lambda n: _top(n) == "tools")
    assert not bad, bad


def test_the_simulator_does_not_depend_on_the_tools():
    bad = _offenders(_files(REPO / "sitl_sim"), lambda n: _top(n) in TOOLS_NAMES)
    assert not bad, bad


# --------------------------------------------------------------- global state at import


def _is_environ(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Attribute)
        and node.attr == "environ"
        and isinstance(node.value, ast.Name)
        and node.value.id == "os"
    ) or (isinstance(node, ast.Name) and node.id == "environ")


ENV_MUTATORS = {"update", "setdefault", "pop", "popitem", "clear", "__setitem__", "__delitem__"}


def _environ_writes_at_import(tree: ast.Module) -> list[int]:
    """Lines of module-level code (class bodies and ``if``/``try``/``with`` blocks included,
    function bodies excluded) that assign, delete or mutate ``os.environ`` or call
    ``os.putenv``/``os.unsetenv``."""
    lines = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            return  # runs when called, not at import
        targets = []
        if isinstance(node, ast.Assign | ast.Delete):
            targets = node.targets
        elif isinstance(node, ast.AugAssign | ast.AnnAssign):
            targets = [node.target]
        if any(isinstance(t, ast.Subscript) and _is_environ(t.value) for t in targets):
            lines.append(node.lineno)
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Attribute) and f.attr in ENV_MUTATORS and _is_environ(f.value):
                lines.append(node.lineno)
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name in {"putenv", "unsetenv"}:
                lines.append(node.lineno)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return lines


def test_the_environ_scan_sees_each_form():
    src = """
import os
from os import environ
os.environ["A"] = "1"
os.environ.setdefault("B", "1")
environ.update(C="1")
del os.environ["D"]
os.putenv("E", "1")
if True:
    os.environ["F"] = "1"
class K:
    os.environ.pop("G", None)
def later():
    os.environ["H"] = "1"
x = os.environ.get("I")
"""
    assert _environ_writes_at_import(ast.parse(src)) == [4, 5, 6, 7, 8, 10, 12]


ENV_AT_IMPORT_TODO: dict = {}  # files allowed to fail the check below, with a reason


@pytest.mark.parametrize(
    "rel",
    [
        pytest.param(rel, marks=ENV_AT_IMPORT_TODO.get(rel, ()), id=rel)
        for rel in (p.relative_to(REPO).as_posix() for f in PACKAGES for p in _files(REPO / f))
    ],
)
def test_no_module_changes_os_environ_at_import(rel):
    lines = _environ_writes_at_import(ast.parse((REPO / rel).read_text()))
    assert not lines, f"{rel} changes os.environ at import, line(s) {lines}"


# ------------------------------------------------------------------------ the package


def test_every_package_is_installed_and_no_generic_name_is():
    """pyproject lists the packages by hand (tools/ installs as coopnav_tools): every folder
    holding modules or package data is listed, and only project-specific top-level names."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    assert cfg["package-dir"] == {"coopnav_tools": "tools"}
    assert {_top(p) for p in listed} == set(PACKAGES.values())
    on_disk = set()
    for folder in PACKAGES:
        for d in [REPO / folder, *(p for p in (REPO / folder).rglob("*") if p.is_dir())]:
            if d.name == "__pycache__" or not any(f.is_file() for f in d.iterdir()):
                continue
            on_disk.add(_module_name(d / "__init__.py"))
    assert on_disk == listed, {"missing": on_disk - listed, "stale": listed - on_disk}
