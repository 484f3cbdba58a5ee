"""Reward terms (SPEC): each a small function of the task state, weighted by `env.reward` (conf/env/default.yaml).

`reward_terms` returns every weighted term by name so each can be logged; the reward is their sum.
"""

from __future__ import annotations

import numpy as np

from bookrl.task.phase import PHASE_POST

TERMS = ("progress", "lateral", "vertical", "yaw", "success", "drop", "action_l2", "slip", "overlap")


def reward_terms(
    w, prev_depth, depth, seat_depth, s, phase, success, dropped, residual, slip_growth, overlap_growth=None
) -> dict:
    """w: weights. prev_depth/depth: leading-face depth before/after the step (m), capped at the seat
    target so pushing beyond it is not rewarded. residual: the learned action (N,6), L2 over motion dims.
    slip_growth: how much the book's in-hand slip grew over the step (m, bookrl.task.slip); growth is penalised
    (slip_per_mm; 0 in the paper's reward, where only the lost grasp, `drop`, is). overlap_growth: how much the
    episode's deepest lateral overlap of the book with the shelf grew over the step (m, bookrl.sim.contacts);
    growth is penalised (overlap_per_mm; beyond the paper, like IndustReal's interpenetration penalty: a policy
    must not learn to lean on a contact model's give)."""
    overlap_growth = np.zeros_like(depth) if overlap_growth is None else overlap_growth
    progress_mm = (np.minimum(depth, seat_depth) - np.minimum(prev_depth, seat_depth)) * 1000.0
    lateral_w = np.where(phase >= PHASE_POST, w["lateral_post_per_mm"], w["lateral_per_mm"])
    return {
        "progress": w["progress_per_mm"] * progress_mm,
        "lateral": -lateral_w * np.abs(s.lateral) * 1000.0,
        "vertical": -w["vertical_per_mm"] * np.abs(s.vertical) * 1000.0,
        "yaw": -w["yaw_per_deg"] * np.abs(np.degrees(s.yaw)),
        "success": w["success_bonus"] * success.astype(np.float64),
        "drop": -w["drop_penalty"] * dropped.astype(np.float64),
        "action_l2": -w["action_l2"] * np.sum(np.square(residual[:, :5]), axis=1),
        "slip": -w["slip_per_mm"] * np.maximum(slip_growth, 0.0) * 1000.0,
        "overlap": -w["overlap_per_mm"] * np.maximum(overlap_growth, 0.0) * 1000.0,
    }
