"""Shared command-line plumbing: an argparse parser whose errors are one line + exit 2."""

from __future__ import annotations

import argparse
import math
import sys
from typing import NoReturn


class UserError(Exception):
    """A mistake in the user's input: reported as one line, exit code 2, no traceback."""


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
