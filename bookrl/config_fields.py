"""A setting declared once: its dataclass field in a typed config node, with its range as the field's metadata.

A node of the typed configuration (bookrl.config_schema) is a dataclass, defined in the module that owns what it
configures where there is one (env.success is bookrl.task.success.SuccessThresholds). Its fields are declared with
the helpers below, each returning a `dataclasses.field`:

    lr: float = positive()                      # > 0
    gamma: float = fraction()                   # in [0, 1]
    epochs: int = count(1)                      # an integer >= 1
    format: str = choice(VIDEO_FORMATS)         # the tuple of the module that owns the allowed values
    n: Optional[int] = count(1, default=None)   # a null is not checked (the type says where null is allowed)

The default is MISSING unless given: every YAML option of the group sets the key (the values live in conf/ only).
metadata["check"] is a callable check(key, value) that raises BookRLError in one line, "KEY=VALUE not allowed;
WHAT"; bookrl.config_schema walks the node tree beside a resolved config and applies each field's check.

Plain Python (no OmegaConf): the task modules declare their thresholds with these, and the deployment runtime
imports those modules without the configuration machinery.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

from bookrl.errors import BookRLError

MISSING: Any = "???"  # omegaconf.MISSING, OmegaConf's marker of a value still to be set (the same string)
SEED_MAX = 2**32  # seeds are integers in [0, SEED_MAX)


def show(value) -> str:
    """A value as the messages write it: true / false / null, 'text', 60 (not 60.0), lists as Python writes them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return f"{value:g}"
    return str(value)


def fail(key: str, value, allowed: str):
    raise BookRLError(f"{key}={show(value)} not allowed; {allowed}")


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"allowed: {lo} {'<' if lo_open else '<='} value {'<' if hi_open else '<='} {hi}"
    if lo is not None:
        return f"must be {'>' if lo_open else '>='} {lo}"
    if hi is not None:
        return f"must be {'<' if hi_open else '<='} {hi}"
    return "must be a finite number"


@dataclass(frozen=True)
class Number:
    """A finite number in [lo, hi]; either end may be open or absent. what: the message's allowed part."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    what: str | None = None

    def __call__(self, key: str, v) -> None:
        ok = is_number(v) and (self.lo is None or (v > self.lo if self.lo_open else v >= self.lo))
        ok = ok and (self.hi is None or (v < self.hi if self.hi_open else v <= self.hi))
        if not ok:
            fail(key, v, self.what or range_text(self.lo, self.hi, self.lo_open, self.hi_open))


@dataclass(frozen=True)
class OneOf:
    allowed: tuple

    def __call__(self, key: str, v) -> None:
        if v not in self.allowed:
            fail(key, v, "allowed: " + ", ".join(str(a) for a in self.allowed))


@dataclass(frozen=True)
class Numbers:
    """A list of `length` finite numbers; positive: each > 0; span: a range [low, high] with 0 <= low <= high."""

    length: int
    positive: bool = False
    span: bool = False
    hi: float | None = None  # each at most this
    what: str | None = None  # the message's allowed part (default: from the above)

    def __call__(self, key: str, v) -> None:
        ok = isinstance(v, list) and len(v) == self.length and all(is_number(x) for x in v)
        if ok and self.positive:
            ok = all(x > 0 for x in v)
        if ok and self.hi is not None:
            ok = all(x <= self.hi for x in v)
        if ok and self.span:
            ok = 0 <= v[0] <= v[1]
        if not ok and self.what:
            fail(key, v, self.what)
        if not ok and self.span:
            fail(key, v, f"must be a range [low, high] with 0 {'<' if self.positive else '<='} low <= high")
        if not ok:
            fail(key, v, f"must be a list of {self.length} finite {'positive ' if self.positive else ''}numbers")


def setting(check: Callable[[str, Any], None] | None = None, default=MISSING, default_factory=None):
    """A node's field: its default (MISSING: set by every YAML option of the group) and its check, if any."""
    meta = {"check": check} if check is not None else {}
    if default_factory is not None:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


def number(lo=None, hi=None, *, lo_open=False, hi_open=False, what=None, default=MISSING):
    return setting(Number(lo, hi, lo_open, hi_open, what), default)


POSITIVE = Number(0, lo_open=True, what="must be > 0")


def positive(what: str | None = None, default=MISSING):
    return setting(Number(0, lo_open=True, what=what) if what else POSITIVE, default)


def nonneg(what: str | None = None, default=MISSING):
    return number(0, what=what or "must be >= 0", default=default)


def fraction(default=MISSING):
    return number(0, 1, what="must be a fraction in [0, 1]", default=default)


def count(minimum: int = 1, default=MISSING):
    return number(minimum, what=f"must be an integer >= {minimum}", default=default)


def finite(default=MISSING):
    return number(default=default)


def choice(allowed: tuple, default=MISSING):
    return setting(OneOf(tuple(allowed)), default)


def vector(length: int, positive: bool = False, default=MISSING, hi: float | None = None, what: str | None = None):
    return setting(Numbers(length, positive=positive, hi=hi, what=what), default)


def pair(default=MISSING, positive: bool = False):
    """A range [low, high] of a drawn quantity, 0 <= low <= high (positive: 0 < low, a size or a density)."""
    return setting(Numbers(2, positive=positive, span=True), default)
