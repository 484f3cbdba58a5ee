"""User-facing errors: one line naming the bad value and what is allowed, non-zero exit."""
from __future__ import annotations

import functools
import sys


class BookRLError(ValueError):
    """A configuration or input error a user can fix; printed as one line."""


EXIT_USAGE = 2


def require(condition: bool, message: str) -> None:
    if not condition:
        raise BookRLError(message)


def cli_guard(fn):
    """Wrap a command-line entry point: BookRLError -> one line on stderr, exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except BookRLError as err:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(EXIT_USAGE)

    return wrapper
