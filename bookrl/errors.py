"""User-facing errors: one line naming the bad value and what is allowed, non-zero exit.

The command-line side (the exit code, the guard around a command) is bookrl.cli's.
"""

from __future__ import annotations


class BookRLError(ValueError):
    """A configuration or input error a user can fix; printed as one line."""


def first_line(err) -> str:
    """The first line of an error's message (a library's may run to pages), or its type's name if it has none."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def require(condition: bool, message: str) -> None:
    if not condition:
        raise BookRLError(message)


def positive_int(value, name: str) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise BookRLError(f"{name}={value!r} is not an integer; must be a positive integer") from None
    require(v > 0, f"{name}={v} not allowed; must be a positive integer")
    return v
