"""Shared command-line plumbing of the command modules: early override checks, one-line errors, exit codes.

Only commands (bookrl.<command>, tools/, experiments/) import it; what they build comes from bookrl.factory, the config
from bookrl.config.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

from bookrl.config import CONF_DIR, compose_config
from bookrl.errors import BookRLError, first_line

GROUPS = ("robot", "env", "nominal", "controller", "eval", "train", "logger", "experiment", "protocol")


def check_group_overrides(argv=None) -> None:
    """Fail with one line before Hydra composes, when a config-group choice does not exist.

    Hydra's own message for this spans several lines and suggests a stack trace variable; users
    should see the bad value and the allowed ones instead.
    """
    for arg in sys.argv[1:] if argv is None else argv:
        if "=" not in arg or arg.startswith("hydra."):
            continue
        key, value = arg.split("=", 1)
        group = key.lstrip("+~")
        if group not in GROUPS:
            continue
        allowed = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
        for choice in value.split(","):  # multirun lists
            if choice and choice not in allowed:
                print(f"error: unknown {group} '{choice}'; allowed: {', '.join(allowed)}", file=sys.stderr)
                sys.exit(2)


EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # the shell's convention for a process ended by SIGINT


def run_main(main) -> None:
    """Entry point of every Hydra command: early override checks (group choices, then the whole
    config composed once and validated, so that a bad value is one line before Hydra starts a run),
    then one-line errors for what the in-function guard (cli_guard) cannot catch."""
    check_group_overrides()
    try:
        precheck(sys.argv[1:], frozen_bank=getattr(main, "frozen_bank", True))
        main()
    except BookRLError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:  # Ctrl-C (in training: a second one; bookrl.run_monitor.StopFlag): one line, not a traceback
        print("interrupted: stopped at once", file=sys.stderr)  # bookrl.train says itself where its last.pt went
        sys.exit(EXIT_INTERRUPTED)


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
    from bookrl.config_schema import validate

    overrides = []
    try:
        from hydra.core.hydra_config import HydraConfig

        overrides = list(HydraConfig.get().overrides.task)
    except (ValueError, ImportError):  # not inside a Hydra run (called from Python)
        pass
    check_override_types(cfg, overrides)
    validate(cfg, explicit=override_keys(overrides), frozen_bank=frozen_bank)


OPTION_FLAGS = ("-m", "--multirun")


def precheck(argv, frozen_bank: bool = True):
    """Compose the config the command will get, check the override types and validate it; with -m, every job of
    the sweep, before the first starts. Hydra's own messages for these are several lines; this raises BookRLError
    (one line). Returns the (first job's) composed config, or None when argv has Hydra options other than -m."""
    from hydra.core.global_hydra import GlobalHydra

    if any(a.startswith("-") and a not in OPTION_FLAGS for a in argv):
        return None  # --cfg, --help, -cn ...: Hydra's own business
    args = [a for a in argv if a not in OPTION_FLAGS]
    multirun = len(args) < len(argv)
    sweeps = [arg for arg, ov in zip(args, _parse(args)) if ov.is_sweep_override()]
    if sweeps and not multirun:
        raise BookRLError(f"{sweeps[0]} is a sweep (several values); add -m to run one job per value, or give one value")
    if GlobalHydra.instance().is_initialized():  # called from inside a Hydra app (tests): nothing to add
        return None
    jobs = sweep_jobs(args) if sweeps else [args]
    first = None
    for i, job in enumerate(jobs):
        try:
            cfg = _checked(job, frozen_bank)
        except BookRLError as err:
            if len(jobs) == 1:
                raise
            swept = " ".join(o for o in job if o.split("=", 1)[0] in {s.split("=", 1)[0] for s in sweeps})
            raise BookRLError(f"multirun job {i} of {len(jobs)} ({swept}): {err}; no job was started") from None
        first = cfg if first is None else first
    return first


def _checked(overrides, frozen_bank: bool):
    from bookrl.config_schema import validate

    try:
        cfg = compose_config(overrides)
    except BookRLError:
        raise
    except Exception as err:  # noqa: BLE001  (Hydra / OmegaConf composition errors -> one line)
        raise BookRLError(composition_message(err)) from None
    check_override_types(cfg, overrides)
    validate(cfg, explicit=override_keys(overrides), frozen_bank=frozen_bank)
    return cfg


def sweep_jobs(overrides) -> list[list[str]]:
    """The override list of every job Hydra's basic sweeper runs for these overrides, in its order."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    return [job for batch in BasicSweeper.split_arguments(_parse(overrides), None) for job in batch]


def _parse(overrides):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        return OverridesParser.create().parse_overrides(list(overrides))
    except Exception as err:  # noqa: BLE001  (OverrideParseException)
        raise BookRLError(f"cannot parse the overrides: {first_line(err)}") from None


def _value_overrides(overrides):
    """Parsed overrides that set a config value (group choices, hydra.* and deletions left out)."""
    for ov in _parse(overrides):
        key = ov.key_or_group
        if not (key in GROUPS or "/" in key or key.startswith("hydra") or ov.is_delete()):
            yield ov


def override_keys(overrides) -> set[str]:
    """Dotted config keys set by command-line overrides (group choices and hydra.* left out)."""
    return {ov.key_or_group for ov in _value_overrides(overrides)}


def check_override_types(cfg, overrides) -> None:
    """Booleans must be given as true / false: OmegaConf would read `no`, `off` or `0` as false and
    `2` as true, and a user who wrote `env.book.randomize=no` may have meant something else."""
    from omegaconf.nodes import BooleanNode

    for ov in _value_overrides(overrides):
        key = ov.key_or_group
        node = _node(cfg, key)
        if not isinstance(node, BooleanNode):
            continue
        values = list(ov.sweep_iterator()) if ov.is_sweep_override() else [ov.value()]
        for v in values:
            if not (isinstance(v, bool) or (v is None and node._is_optional())):
                shown = v if not isinstance(v, str) else repr(v)
                raise BookRLError(f"{key}={shown} not allowed; must be true or false")


def _node(cfg, key):
    node = cfg
    try:
        for part in key.split("."):
            node = node._get_node(part)
            if node is None:
                return None
    except Exception:  # noqa: BLE001  (list indices, interpolations: no node to type-check)
        return None
    return node


_TYPE_WORDS = {"Integer": "an integer", "Float": "a number", "Boolean": "true or false", "String": "a string"}


def composition_message(err) -> str:
    """One line from a Hydra composition error: the key, the value and what is allowed."""
    import re

    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

    cause = err.__cause__ or err.__context__ or err
    full_key = getattr(cause, "full_key", None)
    if isinstance(cause, ValidationError) and full_key:
        msg = getattr(cause, "msg", str(cause))
        m = re.search(r"could not be converted to (\w+)", msg) or re.search(r"is not a valid (bool)", msg)
        if m:
            want = _TYPE_WORDS.get(m.group(1), "true or false" if m.group(1) == "bool" else m.group(1))
            return f"{full_key}={_show(cause.value)} not allowed; must be {want}"
        return f"{full_key}={_show(cause.value)} not allowed; {first_line(msg)}"
    if isinstance(cause, (ConfigAttributeError, ConfigKeyError)) and full_key:
        from bookrl.config_schema import unknown_key_message

        return unknown_key_message(full_key)
    return first_line(err)


def _show(value) -> str:
    from bookrl.config_schema import _show as show

    return show(value)


def hydra_output_dir() -> Path:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)
