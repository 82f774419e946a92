"""The one kind of error a user's mistake raises, and how an entry point shows it: one line
on stderr and exit code 2, never a stack trace."""

from __future__ import annotations

import sys
from typing import NoReturn


class UsageError(ValueError):
    """A user mistake on the command line or in a config: shown as one line, exit code 2."""


def fail(message: str, code: int = 2) -> NoReturn:
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(code)
