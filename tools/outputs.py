"""Writing the tools' output files: JSON, figures, and the check that they can be written
before a long run starts.  Failures raise :class:`OutputError` (one line, exit code 2)."""

from __future__ import annotations

import os

# the JSON writer and the file check live with the CLI plumbing the flight path uses too
from coopnav_mav.cliutil import OutputError, check_dir_writable, check_writable, write_json

__all__ = ["OutputError", "check_dir_writable", "check_writable", "make_dir", "save_figure",
           "write_json"]  # fmt: skip


def make_dir(path: str) -> None:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {path}: {exc.strerror or exc}") from None


def save_figure(fig, path: str, dpi: int = 150) -> None:
    try:
        fig.savefig(path, dpi=dpi)
    except (OSError, ValueError) as exc:
        raise OutputError(f"cannot write {path}: {exc}") from None
