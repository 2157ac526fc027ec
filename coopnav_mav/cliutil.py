"""Shared command-line plumbing: an argparse parser whose errors are one line + exit 2."""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn


class UserError(Exception):
    """A mistake in the user's input: reported as one line, exit code 2, no traceback."""


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error prints ``prog: error: message`` on one line (exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def fail(prog: str, message: str, code: int = 2) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code
