"""Controller modes: how the nominal action and the policy action combine (SPEC).

Actions are in units of the per-step limits, so the same clip applies in training and deployment.
"""

from __future__ import annotations

import numpy as np

MODES = ("nominal", "residual", "ppo_only")
ACTION_DIM = 6  # x, y, z, yaw, pitch (motion, in per-step limits) and the release signal a_g
ACTION_NAMES = ("x", "y", "z", "yaw", "pitch", "release")
MOTION_DIM = 5  # columns 0..4: motion; column RELEASE_COLUMN: the release signal
RELEASE_COLUMN = 5
RELEASE_THRESHOLD = 0.5  # release is requested while grasped where a_g exceeds this (SPEC)
# The largest per-step limit (one action unit) and TCP lead a config or a policy meta may set: 5 cm and 10 deg per
# control step, 25x and 30x the paper's units; beyond them a saturated action is a jump no arm should be sent.
MAX_UNIT_M, MAX_UNIT_DEG = 0.05, 10.0
FUSION_RULES = {"nominal": "nominal", "residual": "clip(nominal + policy, -1, 1)", "ppo_only": "clip(policy, -1, 1)"}
FORWARD_GATE_RULE = "x <= nominal x while grasped, short of the mouth and outside the nominal's alignment gates"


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
    out[:, :MOTION_DIM] = np.clip(out[:, :MOTION_DIM], -1.0, 1.0)
    return out


def gate_forward(action: np.ndarray, nominal: np.ndarray, closed: np.ndarray) -> np.ndarray:
    """The forward gate (env.control.forward_gate, beyond the paper): where `closed` (N bools), the fused
    forward step (column 0) may not exceed the nominal's, which is 0 until the book is aligned. The policy
    keeps every other column, and backward motion. A copy of `action`."""
    out = action.copy()
    out[closed, 0] = np.minimum(out[closed, 0], nominal[closed, 0])
    return out
