"""Controller modes: how the nominal action and the policy action combine (SPEC).

Actions are in units of the per-step limits, so the same clip applies in training and deployment.
"""
from __future__ import annotations

import numpy as np

MODES = ("nominal", "residual", "ppo_only")
ACTION_DIM = 6             # x, y, z, yaw, pitch (motion, per-step limit units), release request
RELEASE_THRESHOLD = 0.5


def fuse(mode: str, nominal: np.ndarray, policy: np.ndarray) -> np.ndarray:
    """(N,6) -> (N,6): motion dims clipped to [-1, 1]; release requested where column 5 > 0.5.

    residual: motion = clip(nominal + policy); release signal = nominal's + policy's, so a zero
    residual is exactly nominal and the policy can advance or veto the release.
    """
    if mode == "nominal":
        out = nominal.copy()
    elif mode == "residual":
        out = nominal + policy
    elif mode == "ppo_only":
        out = policy.copy()
    else:  # validated at config time; this is a programming error
        raise ValueError(f"controller mode '{mode}'; allowed: {', '.join(MODES)}")
    out[:, :5] = np.clip(out[:, :5], -1.0, 1.0)
    return out
