"""Writing the tools' output files: JSON, figures, and the check that they can be written
before a long run starts.  Failures raise :class:`OutputError` (one line, exit code 2)."""

from __future__ import annotations

import os

# the JSON writer and the file check live with the CLI plumbing the flight path uses too
from coopnav_mav.cliutil import OutputError, check_writable, write_json

__all__ = ["OutputError", "check_dir_writable", "check_writable", "make_dir", "save_figure",
           "write_json"]  # fmt: skip


def check_dir_writable(path: str | None) -> None:
    """An output directory: it exists and is writable, or its parent is (it is created)."""
    if path is None:
        return
    if os.path.isdir(path):
        if not os.access(path, os.W_OK):
            raise OutputError(f"cannot write into {path}: not writable")
        return
    if os.path.exists(path):
        raise OutputError(f"cannot write into {path}: not a directory")
    check_writable(path)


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
