"""``coopnav``: the companion application's command line.

Subcommands are registered by their modules (``register(subparsers)``), each setting
``func`` on its leaf parser; ``args.func(args)`` returns the process exit code.  User mistakes (bad flags, missing files, impossible inputs)
end as one line on stderr with exit code 2.
"""

from __future__ import annotations

import sys

from coopnav_mav import __version__
from coopnav_mav.cliutil import OneLineParser, UserError, fail


def build_parser() -> OneLineParser:
    from coopnav_mav import sky
    from tools import experiment

    ap = OneLineParser(
        prog="coopnav",
        description="Cooperative UAV/UGV navigation: GNSS/INS + UWB, UGV motion planned "
        "to minimise the UAV's PDOP.",
    )
    ap.add_argument("--version", action="version", version=f"coopnav {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sky.register(sub)
    experiment.register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = build_parser()
    args = ap.parse_args(argv)
    if not getattr(args, "func", None):
        ap.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except UserError as exc:
        return fail(f"coopnav {args.command}", str(exc))
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        return fail(f"coopnav {args.command}", f"{exc.strerror}: {exc.filename}")
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
