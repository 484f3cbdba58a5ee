"""Checks on what a user passes to the task / env API: one clear error naming the expected shape."""

from __future__ import annotations

import numpy as np

from bookrl.control.fusion import ACTION_DIM, ACTION_NAMES
from bookrl.errors import BookRLError


def check_action(action, n: int, ready: bool = True) -> np.ndarray:
    """(n, 6) real-valued action as float64; anything else raises BookRLError.

    ready: False before the first reset (the task has no state to step from yet).
    NaN / infinite entries pass: the task classifies them as a physics fault of that scene.
    """
    if not ready:
        raise BookRLError("step() before reset(): call env.reset() (or task.reset()) first")
    expected = f"expected shape ({n}, {ACTION_DIM}) = num_envs x ({', '.join(ACTION_NAMES)}), real numbers"
    try:
        import torch

        if isinstance(action, torch.Tensor):
            action = action.detach().cpu()
            if action.is_complex() or action.dtype == torch.bool:
                raise BookRLError(f"action has dtype {action.dtype}; {expected}")
            action = action.numpy()
    except ImportError:
        pass
    try:
        a = np.asarray(action)
    except (TypeError, ValueError) as err:
        raise BookRLError(f"action is not an array ({err}); {expected}") from None
    if a.dtype.kind not in "fiu":
        raise BookRLError(f"action has dtype {a.dtype}; {expected}")
    if a.shape != (n, ACTION_DIM):
        raise BookRLError(f"action has shape {tuple(a.shape)}; {expected}")
    return a.astype(np.float64, copy=False)
