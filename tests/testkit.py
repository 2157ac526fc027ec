"""Helpers shared by the test files: ``from testkit import DATA_DIR, nav_config, ...``.

pyproject.toml puts ``tests/`` on ``sys.path`` (``[tool.pytest.ini_options] pythonpath``),
so every test module imports this one by name; fixtures built on it live in
``conftest.py`` beside it.

* :data:`DATA_DIR`: the real public data in ``tests/data`` (its README says where each file
  came from and under which licence).  Tests read data only from there.
* :func:`nav_config`: the filter's configuration for a scenario's sensors (matched, nominal
  or mismatched models).
* :func:`flight`: a navigator inside the companion's one feed, and the epochs of a stream
  through it (the live app's epoch rule: the tests decide no epoch's end themselves).
* :func:`free_udp_port`: a UDP port on 127.0.0.1 that nothing is bound to right now.
* :func:`child`, :func:`sim_child`, :func:`stop`: child processes that are always stopped
  (SIGTERM, then SIGKILL after a grace period) when the test leaves them.
* :func:`svg_text`: the characters of rich's exported SVG as the terminal shows them.
"""

from __future__ import annotations

import html
import re
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from coopnav_mav.link.transports import free_udp_port  # noqa: F401  (re-exported)

REPO = Path(__file__).resolve().parents[1]
DATA_DIR = REPO / "tests" / "data"
STOP_GRACE_S = 10.0


def nav_config(sc, model: str = "matched", seed: int = 0, **overrides):
    """The filter's ``NavConfig`` for scenario ``sc`` (:func:`coopnav_tools.filter_model.
    nav_config`): by default ``matched``, the scenario's own specs (the filter told the
    truth about its sensors, where a test is about the filter's mechanics);
    ``"mismatched"`` with the run's ``seed`` for what a real filter knows; ``overrides``
    replace or add fields."""
    from coopnav_tools.filter_model import nav_config as filter_nav_config

    return filter_nav_config(sc, model, seed, **overrides)


def flight(cfg, role: str | None = None):
    """``(nav, epochs)``: the navigator of a fresh companion feed with the filter settings
    ``cfg`` (UGV ``parked`` when ``cfg.use_uwb``, else ``absent``; or ``role``), and
    ``epochs(events, edit=None)`` that feeds a world-ordered stream (each event through
    ``edit`` when given) and yields ``(fed_epoch, truth)`` at the end of every UAV GNSS
    epoch -- every event of its instant in -- with the UAV's latest Truth event."""
    from coopnav_mav.core.companion import CompanionConfig
    from coopnav_mav.core.feed import CompanionFeed, drive, instants

    role = role or ("parked" if cfg.use_uwb else "absent")
    feed = CompanionFeed(CompanionConfig(nav=cfg, ugv_role=role), record=False)

    def epochs(events, edit=None):
        stream = events if edit is None else (edit(ev) for ev in events)
        for ep in drive(feed, instants(stream)):
            yield ep, feed.truth.get(cfg.vehicle)

    return feed.companion.nav, epochs


def stop(proc: subprocess.Popen, grace_s: float = STOP_GRACE_S) -> None:
    """SIGTERM a child still running, SIGKILL it if it has not gone after ``grace_s``."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for pipe in (proc.stdin, proc.stdout, proc.stderr):
        if pipe is not None:
            pipe.close()


@contextmanager
def child(argv: Sequence[str], **popen_kw) -> Iterator[subprocess.Popen]:
    """``subprocess.Popen(argv, cwd=REPO, **popen_kw)``, stopped on the way out."""
    popen_kw.setdefault("cwd", REPO)
    proc = subprocess.Popen(list(argv), **popen_kw)
    try:
        yield proc
    finally:
        stop(proc)


def sim_child(*args: str, **popen_kw):
    """``coopnav-sim ARGS`` as a child (context manager, like :func:`child`)."""
    return child([sys.executable, "-m", "sitl_sim", *args], **popen_kw)


def svg_text(svg: str) -> str:
    """The characters of rich's ``export_svg`` as a terminal shows them (rich writes one
    ``<text>`` run per style, spaces as no-break spaces)."""
    runs = re.findall(r"<text[^>]*>([^<]*)</text>", svg)
    return html.unescape("".join(runs)).replace("\xa0", " ")
