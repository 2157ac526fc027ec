"""``coopnav --help`` and each subcommand's ``--help`` start fast: in a fresh interpreter
they import no numpy, scipy, filterpy, pymap3d, pymavlink, mavsdk, rich or matplotlib, nor
the simulator, and few modules of any kind (their time is the bench's ``cli_help``)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from testkit import REPO

pytestmark = pytest.mark.integration

HEAVY = ("numpy", "scipy", "filterpy", "pymap3d", "pymavlink", "mavsdk", "rich", "matplotlib",
         "sitl_sim")  # fmt: skip
MAX_NEW_MODULES = 80  # beyond a bare ``import argparse`` (about 70 of its own)
COMMANDS = ([], ["run"], ["demo"], ["sky"], ["solve"], ["experiment"], ["replay"])

SCRIPT = """
import json, sys
import argparse
before = set(sys.modules)
from coopnav_mav.cli import main
try:
    code = main({argv!r})
except SystemExit as exc:
    code = exc.code
new = sorted(set(sys.modules) - before)
print(json.dumps({{"code": code, "new": new}}), file=sys.stderr)
"""


@pytest.mark.parametrize("words", COMMANDS, ids=lambda w: " ".join(w) or "coopnav")
def test_help_imports_nothing_heavy(words):
    r = subprocess.run([sys.executable, "-c", SCRIPT.format(argv=[*words, "--help"])],
                       capture_output=True, text=True, timeout=60, cwd=REPO)  # fmt: skip
    got = json.loads(r.stderr.strip().splitlines()[-1])
    assert got["code"] in (0, None) and "usage: coopnav" in r.stdout, r.stdout
    heavy = sorted({m.split(".")[0] for m in got["new"]} & set(HEAVY))
    assert heavy == [], heavy
    assert len(got["new"]) <= MAX_NEW_MODULES, (len(got["new"]), got["new"])
