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


def cli_guard(fn=None, *, frozen_bank: bool = True):
    """Wrap a command-line entry point: validate the composed config (bookrl.config_schema) before
    the command runs, then BookRLError -> one line on stderr, exit code 2.

    frozen_bank: the command evaluates on eval.bank (see config_schema.validate); `@cli_guard` alone
    means True.
    """
    if fn is None:
        return functools.partial(cli_guard, frozen_bank=frozen_bank)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            if args:
                _validate(args[0], frozen_bank)
            return fn(*args, **kwargs)
        except BookRLError as err:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(EXIT_USAGE)

    wrapper.frozen_bank = frozen_bank
    return wrapper


def _validate(cfg, frozen_bank: bool) -> None:
    from omegaconf import OmegaConf

    if not OmegaConf.is_config(cfg):
        return
    from bookrl.cli import check_override_types, override_keys
    from bookrl.config_schema import validate

    overrides = []
    try:
        from hydra.core.hydra_config import HydraConfig

        overrides = list(HydraConfig.get().overrides.task)
    except (ValueError, ImportError):  # not inside a Hydra run (called from Python)
        pass
    check_override_types(cfg, overrides)
    validate(cfg, explicit=override_keys(overrides), frozen_bank=frozen_bank)
