"""The screenshot tool on a real lockstep demo (the simulator a child process over UDP):
the picture shows the demo's place, strategy and a 3D error against the simulator's truth."""

from __future__ import annotations

import re

import pytest

from coopnav_mav.app.cli import DEMO_PLACE
from coopnav_tools import screenshot

from testkit import svg_text

pytestmark = pytest.mark.integration


def test_a_short_demo_run_draws_its_dashboard(tmp_path, capsys):
    pytest.importorskip("cairosvg", reason="cairosvg (dev extra) draws the PNG")
    png, svg = tmp_path / "dash.png", tmp_path / "dash.svg"
    code = screenshot.main(["--out", str(png), "--svg", str(svg), "--size", "200x50",
                            "--flight", "20"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    text = svg_text(svg.read_text())
    assert DEMO_PLACE in text and "strategy feasible" in text and "flight 0:00:20" in text
    assert re.search(r"3D error \d+\.\d\d m", text), text  # against the simulator's truth
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
