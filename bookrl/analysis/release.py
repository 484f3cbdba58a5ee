"""The chance that the release would fire were the policy's release column sampled as in training.

Evaluation uses the policy's deterministic (mean) action; training samples the release column a_g as
tanh(mean + std * N(0, 1)) with the policy's learned std (bookrl.policy.release_std). Given the per-step means
over a stall, this is the chance that a sampled release fires within a number of control steps (the fused release
fires above bookrl.control.fusion.RELEASE_THRESHOLD: nominal + a_g for the residual, a_g for ppo_only).
experiments/stalls/release_trace.py traces it over stalled episodes; experiments/stalls/results/stalls_10M.md has the numbers.
"""

from __future__ import annotations

import numpy as np

from bookrl.control.fusion import RELEASE_THRESHOLD


def release_chance(pol_ag, nom_ag, mode: str, std: float, steps: int) -> float:
    """P(the sampled release fires within `steps` control steps), from the per-step means on the stall."""
    from scipy.stats import norm

    loc = np.arctanh(np.clip(pol_ag, -1 + 1e-7, 1 - 1e-7))
    need = RELEASE_THRESHOLD - (nom_ag if mode == "residual" else np.zeros_like(pol_ag))  # the squashed a_g must exceed it
    z = np.arctanh(np.clip(need, -1.0, 1.0))  # +-inf where no a_g (or every a_g) releases
    p = norm.sf((z - loc) / std)
    p = p[-steps:] if len(p) > steps else p
    return float(1.0 - np.prod(1.0 - p))
