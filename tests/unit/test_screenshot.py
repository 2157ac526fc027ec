"""The README's screenshot tool: rich's SVG of the dashboard in fonts that are installed
(braille runs in the face that has them), its PNG at the SVG's size, and bad options
refused before any run."""

from __future__ import annotations

import re
import struct

import pytest

from coopnav_tools import screenshot
from coopnav_tools.sample_view import example_view

from testkit import svg_text

BRAILLE = re.compile("[\u2800-\u28ff]")


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])  # IHDR's width and height


def test_the_svg_names_installed_fonts_and_gives_braille_its_face():
    svg = screenshot.draw(example_view(), (120, 40))
    assert "font-family: Fira Code" not in svg  # rich's web font, absent offline
    assert f"font-family: {screenshot.FONT}, monospace" in svg
    texts = re.findall(r"<text[^>]*>[^<]*</text>", svg)
    braille = [t for t in texts if BRAILLE.search(t)]
    assert braille  # the example's map draws its keep-out circle in braille
    assert all(f'font-family="{screenshot.BRAILLE_FONT}"' in t for t in braille)
    assert not any(screenshot.BRAILLE_FONT in t for t in texts if not BRAILLE.search(t))
    assert "3D error" in svg_text(svg) and "Satellites" in svg_text(svg)


def test_the_png_has_the_svgs_size(tmp_path):
    pytest.importorskip("cairosvg", reason="cairosvg (dev extra) draws the PNG")
    svg = screenshot.draw(example_view(), (80, 24))
    w, h = (float(v) for v in re.search(r'viewBox="0 0 (\S+) (\S+)"', svg).groups())
    out = tmp_path / "dash.png"
    screenshot.to_png(svg, str(out))
    assert _png_size(out) == (int(w), int(h))  # cairosvg truncates


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--size", "80"], "expected WIDTHxHEIGHT"),
        (["--size", "30x8"], "at least 40x10"),
        (["--flight", "0"], "--flight"),
        (["--out", "/proc/nope/dash.png"], "/proc/nope"),
    ],
)
def test_bad_options_are_one_line_and_exit_2_before_any_run(argv, says, capsys):
    with pytest.raises(SystemExit) as exc:
        code = screenshot.main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert says in err and "\n" not in err and "Traceback" not in err
