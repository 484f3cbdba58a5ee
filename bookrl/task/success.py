"""Success in simulation (SPEC / paper): all seven conditions for 4 consecutive control updates.

`evaluate_success` returns the per-criterion flags with the numbers behind them, so a failed episode
can say which condition failed and by how much.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from bookrl.config_fields import count, number, positive
from bookrl.task.slot_frame import TaskState


@dataclass(frozen=True)
class SuccessThresholds:
    """env.success (conf/env/default.yaml; SPEC / paper): the config node itself (bookrl.config_schema), each field
    with its range."""

    rear_outside_max_m: float = positive()  # rear face at most this far outside the mouth
    lead_from_back_max_m: float = positive()  # leading face within this of the slot back
    lateral_tolerance_m: float = positive()  # full lateral containment, with this numerical tolerance
    vertical_max_m: float = positive()  # vertical error below this
    yaw_max_deg: float = positive()  # yaw error below this
    upright_min_dot: float = number(-1, 1, what="allowed: -1 <= upright_min_dot <= 1 (a cosine)")  # upright-axis dot, at least
    hold_updates: int = count(1)  # consecutive control updates all conditions must hold
    insufficient_depth_release_m: float = positive()  # failure label: released with the leading face less deep than this
    # deepest lateral overlap (mm) of the book with anything but the robot that a success may have reached at any
    # step of its episode (bookrl.task.verdict; None: no bound, the paper's verdict alone; needs env.contact.metrics)
    max_overlap_mm: float | None = positive("must be > 0 (mm), or null for the paper's verdict alone", default=None)

    @classmethod
    def from_cfg(cls, cfg) -> "SuccessThresholds":
        def value(k):
            if k == "hold_updates":
                return int(cfg[k])
            return None if cfg.get(k) is None else float(cfg[k])

        return cls(**{k: value(k) for k in cls.__dataclass_fields__})


CRITERIA = ("released", "rear_inside", "lead_deep", "lateral_inside", "vertical_ok", "yaw_ok", "upright_ok")


class SuccessCheck(NamedTuple):
    flags: dict  # criterion -> (N,) bool, and "all"
    values: dict  # the number behind each criterion (m, deg, dot), what its threshold is compared with


def evaluate_success(
    s: TaskState, released: np.ndarray, slot_width: np.ndarray, slot_depth: np.ndarray, th: SuccessThresholds
) -> SuccessCheck:
    half_w = 0.5 * slot_width + th.lateral_tolerance_m
    values = {
        "rear_depth_m": s.rear_depth,  # >= -rear_outside_max_m
        "lead_from_back_m": slot_depth - s.lead_depth,  # <= lead_from_back_max_m
        "lateral_margin_m": np.minimum(s.y_min + half_w, half_w - s.y_max),  # >= 0: inside the gap (+ tolerance)
        "vertical_m": s.vertical,  # |.| < vertical_max_m
        "yaw_deg": np.degrees(s.yaw),  # |.| < yaw_max_deg
        "upright_dot": s.upright,  # >= upright_min_dot
    }
    flags = {
        "released": released.astype(bool),
        "rear_inside": s.rear_depth >= -th.rear_outside_max_m,
        "lead_deep": s.lead_depth >= slot_depth - th.lead_from_back_max_m,
        "lateral_inside": (s.y_min >= -half_w) & (s.y_max <= half_w),
        "vertical_ok": np.abs(s.vertical) < th.vertical_max_m,
        "yaw_ok": np.abs(values["yaw_deg"]) < th.yaw_max_deg,
        "upright_ok": s.upright >= th.upright_min_dot,
    }
    flags["all"] = np.logical_and.reduce([flags[k] for k in CRITERIA])
    return SuccessCheck(flags, values)


# Failure modes, decided at the end of an episode that did not succeed.
FAILURE_MODES = (
    "success",
    "physics_fault",
    "dropped",
    "grasp_lost",
    "stalled",
    "insufficient_depth",
    "incomplete_seating",
    "misaligned",
    "neighbour_disturbed",  # appended: the indices above are unchanged
    "penetrated",  # appended too
)
MODE_INDEX = {m: i for i, m in enumerate(FAILURE_MODES)}


def classify(
    success,
    fault,
    dropped,
    grasp_lost,
    released,
    release_depth,
    flags,
    insufficient_depth_release_m: float,
    disturbed=None,
    penetrated=None,
) -> np.ndarray:
    """Index into FAILURE_MODES for finished episodes (vectorised, first matching rule wins, in the order
    physics_fault, penetrated, dropped, grasp_lost, neighbour_disturbed, stalled, insufficient_depth,
    incomplete_seating, misaligned).

    penetrated: the book sank deeper than success.max_overlap_mm into a neighbour or a wall at some step (None =
    not judged): what followed happened in a world a real shelf does not allow, so it ranks right after a fault,
    whatever else went wrong afterwards, and a success by the paper's criteria alone is one of them.
    dropped: the book fell (off the shelf or over); grasp_lost: it slid or turned out of the fingers
    before release (typically a jam in the slot while the tool kept moving); neighbour_disturbed: a movable
    neighbour was knocked off the shelf or toppled (bookrl.task.disturbance; None = none was); stalled: still
    grasped at the timeout, never released.
    """
    depth_ok = flags["rear_inside"] & flags["lead_deep"]
    mode = np.full(success.shape, MODE_INDEX["misaligned"], dtype=np.int64)
    mode = np.where(~depth_ok, MODE_INDEX["incomplete_seating"], mode)
    mode = np.where(~depth_ok & (release_depth < insufficient_depth_release_m), MODE_INDEX["insufficient_depth"], mode)
    mode = np.where(~released, MODE_INDEX["stalled"], mode)
    if disturbed is not None:
        mode = np.where(disturbed, MODE_INDEX["neighbour_disturbed"], mode)
    mode = np.where(grasp_lost, MODE_INDEX["grasp_lost"], mode)
    mode = np.where(dropped, MODE_INDEX["dropped"], mode)
    if penetrated is not None:
        mode = np.where(penetrated, MODE_INDEX["penetrated"], mode)
    mode = np.where(fault, MODE_INDEX["physics_fault"], mode)
    return np.where(success, MODE_INDEX["success"], mode)
