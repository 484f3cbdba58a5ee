"""Shared fixtures: configs composed exactly as the command-line tools compose them."""
from __future__ import annotations

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from bookrl.cli import CONF_DIR


def make_cfg(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


@pytest.fixture
def cfg_factory():
    return make_cfg


def run_to_end(task, rows, policy=None, max_steps=None):
    """Run one episode per row (all rows at once, one scene each). Returns (modes, steps, errors at end)."""
    n = task.n
    task.reset(None, rows)
    done = np.zeros(n, bool)
    modes = np.full(n, -1)
    steps = np.zeros(n, int)
    errors = {}
    for _ in range(max_steps or task.max_steps):
        action = np.zeros((n, 6)) if policy is None else policy(task)
        _, _, _, term, trunc, info = task.step(action)
        fin = (term | trunc) & ~done
        if fin.any():
            modes[fin] = info["mode"][fin]
            steps[fin] = task.steps[fin]
            for k, v in task.final_errors().items():
                errors.setdefault(k, np.full(n, np.nan))[fin] = v[fin]
        done |= fin
        if done.all():
            break
    return modes, steps, errors
