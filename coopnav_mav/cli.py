"""``coopnav``: the companion application's command line.

Two kinds of subcommand:

* the application's own (``run``, ``demo``, ``sky``, ``solve``), registered by their modules (``register(subparsers)``),
  each setting ``func`` on its leaf parser; ``args.func(args)`` returns the exit code;
* tool subcommands (``experiment``, ``replay``), served by the ``coopnav_tools`` package and listed in
  :data:`TOOL_COMMANDS`.  ``coopnav TOOL ARGS...`` imports the tool's module only then and
  hands ``ARGS`` to its ``main(argv) -> int``, which parses them itself.  Importing this
  module or building its parser therefore imports neither ``coopnav_tools`` nor
  ``sitl_sim``: the flight path does not depend on them (tests/unit/test_architecture.py).

User mistakes (bad flags, missing files, impossible inputs) end as one line on stderr with
exit code 2, whichever kind of subcommand made them.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import sys

from coopnav_mav import __version__
from coopnav_mav.cliutil import OneLineParser, UserError, fail

TOOL_COMMANDS: dict[str, tuple[str, str]] = {
    # name: (module whose main(argv: list[str]) -> int runs it, one line for --help).
    # A tool parses its own argv; its parser's prog should read "coopnav NAME".
    "experiment": (
        "coopnav_tools.experiment",
        "the paper's experiments and ours: pdop-reduction, uwb-gain, uwb-indoor, table, all",
    ),
    "replay": ("coopnav_tools.replay", "summarise logs and replay them through the companion"),
}


def run_tool(name: str, argv: list[str]) -> int:
    """Import the tool behind ``coopnav NAME`` and run it on ``argv`` (the words after NAME)."""
    module = importlib.import_module(TOOL_COMMANDS[name][0])
    return int(module.main(argv))


def build_parser() -> OneLineParser:
    from coopnav_mav import sky, solve
    from coopnav_mav.app import cli as app_cli

    ap = OneLineParser(
        prog="coopnav",
        description="Cooperative UAV/UGV navigation: GNSS/INS + UWB, UGV motion planned "
        "to minimise the UAV's PDOP.",
    )
    ap.add_argument("--version", action="version", version=f"coopnav {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    app_cli.register(sub)
    sky.register(sub)
    solve.register(sub)
    for name, (_module, help_text) in TOOL_COMMANDS.items():
        # Listed for --help; main() hands a tool's words to the tool before parsing them.
        tool = sub.add_parser(name, help=help_text, add_help=False)
        tool.set_defaults(func=_tool_without_args(name))
    return ap


def _tool_without_args(name: str):
    def run(args: argparse.Namespace) -> int:
        return run_tool(name, [])

    return run


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in TOOL_COMMANDS:
        command, run = argv[0], functools.partial(run_tool, argv[0], argv[1:])
    else:
        ap = build_parser()
        args = ap.parse_args(argv)
        if not getattr(args, "func", None):
            ap.print_help(sys.stderr)
            return 2
        command, run = args.command, functools.partial(args.func, args)
    try:
        return int(run())
    except UserError as exc:
        return fail(f"coopnav {command}", str(exc))
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        return fail(f"coopnav {command}", f"{exc.strerror}: {exc.filename}")
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
