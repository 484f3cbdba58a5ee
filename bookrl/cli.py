"""Shared command-line plumbing: early override checks, building the task/env from a config."""
from __future__ import annotations

import sys
from pathlib import Path

from bookrl.errors import BookRLError, require
from bookrl.robot import REPO_ROOT, robot_from_cfg

CONF_DIR = REPO_ROOT / "conf"

from omegaconf import OmegaConf  # noqa: E402

OmegaConf.register_new_resolver("mul", lambda a, b: a * b, replace=True)
GROUPS = ("robot", "env", "nominal", "controller", "eval", "train", "logger", "experiment", "protocol")


def check_group_overrides(argv=None) -> None:
    """Fail with one line before Hydra composes, when a config-group choice does not exist.

    Hydra's own message for this spans several lines and suggests a stack trace variable; users
    should see the bad value and the allowed ones instead.
    """
    for arg in (sys.argv[1:] if argv is None else argv):
        if "=" not in arg or arg.startswith("hydra."):
            continue
        key, value = arg.split("=", 1)
        group = key.lstrip("+~")
        if group not in GROUPS:
            continue
        allowed = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
        for choice in value.split(","):   # multirun lists
            if choice and choice not in allowed:
                print(f"error: unknown {group} '{choice}'; allowed: {', '.join(allowed)}", file=sys.stderr)
                sys.exit(2)


def run_main(main) -> None:
    """Entry point of every Hydra command: early override checks, then one-line errors for what the
    in-function guard (errors.cli_guard) cannot catch (e.g. raised while Hydra composes)."""
    check_group_overrides()
    try:
        main()
    except BookRLError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)


def hydra_output_dir() -> Path:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def make_task(cfg, num_envs: int | None = None, mode: str | None = None, seed: int | None = None,
              contact_metrics: bool | None = None):
    """contact_metrics overrides env.contact.metrics (training collects without them: they cost time)."""
    from bookrl.insertion import InsertionTask

    robot = robot_from_cfg(cfg.robot)
    env_cfg = cfg.env.copy()
    if num_envs is not None:
        env_cfg.num_envs = int(num_envs)
    if contact_metrics is not None:
        env_cfg.contact.metrics = bool(contact_metrics)
    return InsertionTask(robot, env_cfg, cfg.nominal, mode or str(cfg.controller.mode),
                         seed=int(cfg.seed if seed is None else seed))


def make_env(cfg, **kwargs):
    from bookrl.env import BookInsertionEnv

    return BookInsertionEnv(make_task(cfg, **kwargs))


def positive_int(value, name: str) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise BookRLError(f"{name}={value!r} is not an integer; must be a positive integer") from None
    require(v > 0, f"{name}={v} not allowed; must be a positive integer")
    return v
