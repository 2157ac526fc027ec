"""The README's picture of the dashboard, drawn from a real run: ``python -m
coopnav_tools.screenshot [--out docs/img/dashboard.png] [--size 120x40] [--flight 150]``.

It flies the demo (``coopnav demo``'s scenario, seed and place) in lockstep: the simulator
as a child process over UDP on 127.0.0.1, the companion app in this process, headless.
After ``--flight`` seconds of flight it takes the app's dashboard view of that instant,
draws it on rich's recording console at ``--size`` (``Console(record=True)``,
``export_svg``) and converts the SVG to PNG with cairosvg (PyPI; it needs the cairo
library, Debian's ``libcairo2``).  ``--svg FILE`` keeps the SVG too.  The link rates are
those of a lockstep run: the simulator sends as fast as the companion answers, so they are
per second of wall time, many times the data's rates.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys

from coopnav_mav.cliutil import OneLineParser, UserError, check_writable, positive_float

DEFAULT_OUT = os.path.join("docs", "img", "dashboard.png")
DEFAULT_SIZE = (120, 40)
DEFAULT_FLIGHT_S = 150.0
FONT = "DejaVu Sans Mono"  # Debian's fonts-dejavu-core: box drawing and braille included
FONT_ASPECT = 0.602  # its advance width over its size
BRAILLE_FONT = "DejaVu Sans"  # the map's braille cells: not in the monospaced face
BRAILLE_RUN = re.compile(r"<text( [^>]*>[^<]*[\u2800-\u28ff][^<]*</text>)")
STARTUP_S = 60.0  # wall seconds to wait for the simulator's first epoch


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 120x40: {text!r}") from None
    if w < 40 or h < 10:
        raise argparse.ArgumentTypeError(f"at least 40x10: {text!r}")
    return w, h


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="python -m coopnav_tools.screenshot",
                      description="Draw the dashboard of a real lockstep demo run as a PNG.")  # fmt: skip
    p.add_argument("--out", default=DEFAULT_OUT, metavar="FILE.png",
                   help=f"the picture (default {DEFAULT_OUT})")  # fmt: skip
    p.add_argument("--svg", metavar="FILE.svg", help="also keep rich's SVG (default: none)")
    p.add_argument("--size", type=_size, default=DEFAULT_SIZE, metavar="WxH",
                   help="the terminal's columns x rows (default 120x40)")  # fmt: skip
    p.add_argument(
        "--flight",
        type=positive_float,
        default=DEFAULT_FLIGHT_S,
        metavar="S",
        help=f"seconds of flight before the picture (default {DEFAULT_FLIGHT_S:g})",
    )
    return p


def demo_view(flight_s: float):
    """The dashboard view of the demo after ``flight_s`` seconds of a lockstep flight."""
    import time
    from types import SimpleNamespace

    from coopnav_mav.app import cli as app_cli
    from coopnav_mav.app.config import companion_config
    from coopnav_mav.app.runner import AppOptions, CompanionApp
    from coopnav_mav.link.transports import free_udp_port

    pu, pg = free_udp_port(), free_udp_port()
    where = f"{app_cli.DEMO_SCENARIO} at {app_cli.DEMO_PLACE}"
    opts = AppOptions(uav_url=f"udpin:127.0.0.1:{pu}", ugv_url=f"udpin:127.0.0.1:{pg}", arm=True,
                      site=where)  # fmt: skip
    demo = SimpleNamespace(
        scenario=app_cli.DEMO_SCENARIO, seed=app_cli.DEMO_SEED, constellation=None
    )
    argv = app_cli._sim_argv(demo, flight_s + 30.0, app_cli.DEMO_LLA) + [
        "--clock", "lockstep", "--uav", f"udpout:127.0.0.1:{pu}",
        "--ugv", f"udpout:127.0.0.1:{pg}", "--quiet", "--parent-pid", str(os.getpid()),
    ]  # fmt: skip
    app = CompanionApp(opts, companion_config())  # headless: the view is taken, not drawn
    child = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    app.child = child
    t0 = time.monotonic()
    seen = 0
    try:
        while not app.step():
            if app.epochs > seen:  # a view each epoch, as the dashboard would: its histories
                seen = app.epochs
                view = app.view()
            first, last = app._first_epoch_t, app._last_epoch_t
            if first is None and time.monotonic() - t0 > STARTUP_S:
                raise UserError(f"no epoch from the simulator within {STARTUP_S:g} s")
            if first is not None and last - first >= flight_s - 1e-6:
                return view
        raise UserError(f"the run ended before {flight_s:g} s of flight: {app.end_reason}")
    finally:
        app.stop()
        app.close()
        app_cli._stop_child(child, finished=False)


def draw(view, size: tuple[int, int], title: str = "coopnav demo") -> str:
    """``view`` on rich's recording console of ``size`` (columns, rows), as SVG text."""
    import io

    from rich.console import Console

    from coopnav_mav.ui.dashboard import render

    w, h = size
    console = Console(width=w, height=h, record=True, file=io.StringIO(), force_terminal=True,
                      color_system="truecolor")  # fmt: skip
    console.print(render(view))
    # rich names Fira Code from the web; offline, cairo would fall back to a font of other
    # widths, so name one that is installed, with its own aspect ratio
    svg = console.export_svg(title=title, font_aspect_ratio=FONT_ASPECT)
    svg = svg.replace("font-family: Fira Code, monospace", f"font-family: {FONT}, monospace")
    # cairo draws each <text> in one font, without fallback per glyph: the map's braille
    # runs name the proportional face that has them (rich's textLength keeps the columns)
    return BRAILLE_RUN.sub(rf'<text font-family="{BRAILLE_FONT}"\1', svg)


def to_png(svg: str, path: str) -> None:
    """SVG text to a PNG file (cairosvg; a clear line when it or cairo is missing)."""
    try:
        import cairosvg
    except (ImportError, OSError) as exc:  # OSError: cairosvg without the cairo library
        raise UserError(f"needs cairosvg and the cairo library (pip install cairosvg; "
                        f"Debian: apt install libcairo2): {exc}") from None  # fmt: skip
    cairosvg.svg2png(bytestring=svg.encode("utf-8"), write_to=path)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        check_writable(args.out)
        check_writable(args.svg)
        svg = draw(demo_view(args.flight), args.size)
        if args.svg:
            with open(args.svg, "w", encoding="utf-8") as fh:
                fh.write(svg)
        to_png(svg, args.out)
    except UserError as exc:
        print(f"screenshot: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"screenshot: {args.out} ({args.size[0]}x{args.size[1]}, after {args.flight:g} s of flight)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
