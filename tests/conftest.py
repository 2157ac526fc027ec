"""Shared pytest wiring: markers by directory and the child-process fixture.

Plain helpers (``DATA_DIR``, ``nav_config``, ``free_udp_port``, ``child``/``sim_child``)
live in ``testkit.py`` beside this file and are imported by name; fixtures are here.

Markers (registered in pyproject.toml):

* ``integration``: the test opens sockets, starts child processes or runs the simulator for
  more than a few seconds.  Every test under ``tests/integration/`` gets it here; a test
  elsewhere that does such things marks itself.
* ``slow``: the test takes more than about five seconds.

``make test-fast`` runs ``-m "not slow and not integration"``; ``make test`` and CI run all.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest

from testkit import child

INTEGRATION_DIR = Path(__file__).resolve().parent / "integration"


def pytest_collection_modifyitems(config, items):
    for item in items:
        if INTEGRATION_DIR in item.path.parents:
            item.add_marker(pytest.mark.integration)


@pytest.fixture
def spawn() -> Iterator:
    """``spawn(argv, **popen_kw) -> Popen``: children started in a test, every one stopped
    (SIGTERM, then SIGKILL) when the test ends, whatever happened in it."""
    with ExitStack() as stack:
        yield lambda argv, **kw: stack.enter_context(child(argv, **kw))
