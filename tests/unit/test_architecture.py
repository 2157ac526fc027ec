"""The core stays pure: no I/O libraries, no clock, no files, no upward imports."""

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[2] / "coopnav_mav" / "core"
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
}
FORBIDDEN_PREFIXES = ("coopnav_mav.link", "coopnav_mav.ui", "coopnav_mav.cli", "tools")
FORBIDDEN_CALLS = {"open", "input", "print"}


def _core_files():
    files = sorted(CORE.rglob("*.py"))
    assert files, "no core modules found"
    return files


def test_core_imports_nothing_impure():
    bad = []
    for path in _core_files():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for n in names:
                if n.split(".")[0] in FORBIDDEN_MODULES or n.startswith(FORBIDDEN_PREFIXES):
                    bad.append(f"{path.relative_to(CORE)}: import {n}")
    assert not bad, bad


def test_core_does_no_file_io_or_printing():
    bad = []
    for path in _core_files():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                if node.func.id in FORBIDDEN_CALLS:
                    bad.append(f"{path.relative_to(CORE)}:{node.lineno}: {node.func.id}()")
            if isinstance(node, ast.Attribute) and node.attr in {"now", "utcnow", "today"}:
                bad.append(f"{path.relative_to(CORE)}:{node.lineno}: .{node.attr}")
    assert not bad, bad
