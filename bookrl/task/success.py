"""Success in simulation (SPEC / paper): all seven conditions for 4 consecutive control updates.

`evaluate_success` returns the per-criterion flags with the numbers behind them, so a failed episode
can say which condition failed and by how much.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bookrl.task.slot_frame import TaskState


@dataclass(frozen=True)
class SuccessThresholds:
    rear_outside_max_m: float = 0.012        # rear face at most 12 mm outside the mouth
    lead_from_back_max_m: float = 0.0552     # leading face within 55.2 mm of the slot back
    lateral_tolerance_m: float = 0.0015      # full lateral containment, 1.5 mm numerical tolerance
    vertical_max_m: float = 0.015            # vertical error below 15 mm
    yaw_max_deg: float = 8.0                 # yaw error below 8 deg
    upright_min_dot: float = 0.85            # upright-axis dot product at least 0.85
    hold_updates: int = 4                    # consecutive control updates

    @classmethod
    def from_cfg(cls, cfg) -> "SuccessThresholds":
        return cls(**{k: type(getattr(cls, k))(v) for k, v in dict(cfg).items()}) if cfg else cls()


CRITERIA = ("released", "rear_inside", "lead_deep", "lateral_inside", "vertical_ok", "yaw_ok", "upright_ok")


def evaluate_success(s: TaskState, released: np.ndarray, slot_width: np.ndarray, slot_depth: np.ndarray,
                     th: SuccessThresholds) -> dict:
    half_w = 0.5 * slot_width + th.lateral_tolerance_m
    flags = {
        "released": released.astype(bool),
        "rear_inside": s.rear_depth >= -th.rear_outside_max_m,
        "lead_deep": s.lead_depth >= slot_depth - th.lead_from_back_max_m,
        "lateral_inside": (s.y_min >= -half_w) & (s.y_max <= half_w),
        "vertical_ok": np.abs(s.vertical) < th.vertical_max_m,
        "yaw_ok": np.abs(np.degrees(s.yaw)) < th.yaw_max_deg,
        "upright_ok": s.upright >= th.upright_min_dot,
    }
    flags["all"] = np.logical_and.reduce([flags[k] for k in CRITERIA])
    return flags


# Failure modes, decided at the end of an episode that did not succeed.
FAILURE_MODES = ("success", "physics_fault", "dropped", "grasp_lost", "stalled", "insufficient_depth",
                 "incomplete_seating", "misaligned")
MODE_INDEX = {m: i for i, m in enumerate(FAILURE_MODES)}
SHALLOW_RELEASE_M = 0.090   # released with the leading face less than this deep = insufficient depth


def classify(success, fault, dropped, grasp_lost, released, release_depth, flags) -> np.ndarray:
    """Index into FAILURE_MODES for finished episodes (vectorised, first matching rule wins).

    dropped: the book fell (off the shelf or over); grasp_lost: it slid or turned out of the fingers
    before release (typically a jam in the slot while the tool kept moving); stalled: still grasped
    at the timeout, never released.
    """
    depth_ok = flags["rear_inside"] & flags["lead_deep"]
    mode = np.full(success.shape, MODE_INDEX["misaligned"], dtype=np.int64)
    mode = np.where(~depth_ok, MODE_INDEX["incomplete_seating"], mode)
    mode = np.where(~depth_ok & (release_depth < SHALLOW_RELEASE_M), MODE_INDEX["insufficient_depth"], mode)
    mode = np.where(~released, MODE_INDEX["stalled"], mode)
    mode = np.where(grasp_lost, MODE_INDEX["grasp_lost"], mode)
    mode = np.where(dropped, MODE_INDEX["dropped"], mode)
    mode = np.where(fault, MODE_INDEX["physics_fault"], mode)
    return np.where(success, MODE_INDEX["success"], mode)
