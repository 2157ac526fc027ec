"""Shared command-line plumbing: an argparse parser whose errors are one line + exit 2; the
long-running loops' start-up heap kept out of the collector's way (:func:`settled_heap`)."""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import os
import sys
from typing import NoReturn


@contextlib.contextmanager
def settled_heap():
    """For a long run loop: collect once, then keep everything alive now (the modules, the
    MAVLink dialect, the configuration: ~90,000 objects) out of the cyclic collector's
    sight while the loop runs (``gc.freeze``; ``gc.unfreeze`` on the way out, so that the
    interpreter's exit collects them as usual).  The collector still runs on what the run
    allocates, but its full passes no longer walk the start-up's objects: one took
    ~150 ms, a pause in the middle of an epoch.  Reference counting frees frozen objects
    as before."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


class UserError(Exception):
    """A mistake in the user's input: reported as one line, exit code 2, no traceback."""


class OutputError(UserError):
    """An output file or directory that cannot be written (one line)."""


def check_writable(path: str | None) -> None:
    """Fail before a long run, not after it, when an output file cannot be written: the
    file is opened for appending (and removed again when it did not exist), so what the
    permission bits do not say -- a read-only or virtual file system, a full quota, root on
    ``/proc`` -- is found now."""
    if path is None:
        return
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise OutputError(f"cannot write {path}: it is a directory")
    if not os.path.isdir(parent):
        raise OutputError(f"cannot write {path}: no such directory")
    existed = os.path.exists(path)
    try:
        with open(path, "a"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    if not existed:
        with contextlib.suppress(OSError):
            os.remove(path)


def check_dir_writable(path: str | None) -> None:
    """An output directory: created now when missing (its parent must exist), and a file
    can be made in it; otherwise one line (:class:`OutputError`) before any work."""
    if path is None:
        return
    import tempfile  # here: the command lines' --help must stay light

    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputError(f"cannot write into {path}: not a directory")
    if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        # never makedirs: run as root it would make any path up, /nonexistent/... included
        raise OutputError(f"cannot write into {path}: no such directory")
    try:
        if not os.path.isdir(path):
            os.mkdir(path)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write into {path}: {exc.strerror or exc}") from None


def write_json(path: str, payload: dict) -> None:
    """``payload`` as indented strict JSON (NaN and infinities written as null, numpy
    values as Python's: :func:`json_safe`), written whole to a temporary file beside
    ``path`` and renamed onto it: a failure never leaves half a file."""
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


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error prints ``prog: error: message`` on one line (exit 2).

    The one parser class of every coopnav command line (``coopnav``, ``coopnav-sim``,
    ``python -m coopnav_tools.experiment``).  ``strict=True`` makes a subcommand reject unknown
    flags itself, so the message names the subcommand rather than the top-level program."""

    def __init__(self, *args, strict: bool = False, **kwargs):
        super().__init__(*args, **kwargs)
        self._strict = strict

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        ns, extras = super().parse_known_args(args, namespace)
        if self._strict and extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return ns, extras


def fail(prog: str, message: str, code: int = 2) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


def positive_int(text: str) -> int:
    """An argparse ``type``: an integer >= 1 (a bad one is argparse's one-line error)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1: {text!r}")
    return v


def positive_float(text: str) -> float:
    """An argparse ``type``: a finite number > 0 (a bad one is argparse's one-line error)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0: {text!r}")
    return v


def json_safe(x):
    """``x`` with every NaN or infinite float (numpy's included) replaced by None, numpy
    scalars and arrays by Python numbers and lists: what strict JSON can hold (a run
    without a solution has no RMS, and says so as null)."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if hasattr(x, "tolist"):  # numpy scalar or array
        return json_safe(x.tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
