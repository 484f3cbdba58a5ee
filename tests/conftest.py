"""Shared fixtures: configs composed exactly as the command-line tools compose them."""

from __future__ import annotations

import numpy as np
import pytest

from bookrl.config import compose_config


def make_cfg(*overrides):
    return compose_config(overrides)


@pytest.fixture
def cfg_factory():
    return make_cfg


def run_to_end(task, rows, policy=None, max_steps=None):
    """One episode per row through the episode runner (bookrl.episodes) on an env over `task`, with
    enough scenes for all rows at once. policy(task) -> (N, 6) action (None = zeros); max_steps
    truncates the episodes early. Returns (failure-mode indices, steps, final metrics) in row order."""
    import torch

    from bookrl.env import BookInsertionEnv
    from bookrl.episodes import run_episodes
    from bookrl.insertion import METRICS
    from bookrl.task.success import MODE_INDEX

    env = BookInsertionEnv(task)  # not closed here: the caller owns the task
    saved = task.max_steps
    task.max_steps = int(max_steps or task.max_steps)
    try:
        if policy is None:
            act = lambda td: td.set("action", torch.zeros(task.n, 6))  # noqa: E731
        else:
            act = lambda td: td.set("action", torch.as_tensor(policy(task), dtype=torch.float32))  # noqa: E731
        results = run_episodes(env, act, rows)
    finally:
        task.max_steps = saved
    modes = np.array([MODE_INDEX[r["failure_mode"]] for r in results])
    steps = np.array([r["steps"] for r in results])
    errors = {k: np.array([r[k] for r in results]) for k in METRICS}
    return modes, steps, errors
