"""Writing the tools' output files: JSON, figures, and the check that they can be written
before a long run starts.  Failures raise :class:`OutputError` (one line, exit code 2)."""

from __future__ import annotations

import contextlib
import json
import os

from coopnav_mav.cliutil import UserError, json_safe


class OutputError(UserError):
    """An output file or directory that cannot be written (one line)."""


def write_json(path: str, payload: dict) -> None:
    """``payload`` as indented strict JSON (NaN and infinities written as null), written
    whole to a temporary file beside ``path`` and renamed onto it: a failure never leaves
    half a file."""
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(json_safe(payload), fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        raise


def check_writable(path: str | None) -> None:
    """Fail before a long run, not after it, when an output file cannot be written."""
    if path is None:
        return
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise OutputError(f"cannot write {path}: no such directory")
    if os.path.isdir(path) or not os.access(parent, os.W_OK):
        raise OutputError(f"cannot write {path}: not a writable file")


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
