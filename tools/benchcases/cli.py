"""The command line's start-up: ``coopnav --help`` and each subcommand's ``--help`` as a
fresh process (``python -m coopnav_mav ... --help``), the interpreter's own start-up
included.

* ``cli_help``: every one of them once, one after another; ``extra`` the time of each and
  the slowest (goal <= 0.5 s each);
* ``python_startup``: ``python -c pass``, the floor.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
COMMANDS = ("", "run", "demo", "sky", "solve", "experiment", "replay")


def _once(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True)  # fmt: skip
    return time.perf_counter() - t0


def _help():
    def run() -> dict:
        each = {c or "coopnav": _once([sys.executable, "-m", "coopnav_mav", *c.split(), "--help"])
                for c in COMMANDS}  # fmt: skip
        return {"max_s": max(each.values()), **{f"{k}_s": v for k, v in each.items()}}

    return run


def _python():
    return lambda: _once([sys.executable, "-c", "pass"])


CASES = {"cli_help": _help, "python_startup": _python}
REPEATS = {"cli_help": 5, "python_startup": 5}
