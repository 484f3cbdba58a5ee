"""Episode-ending events other than success: a physics fault, a dropped book, a lost grasp. Pure numpy.

physics fault: non-finite state, a book faster than `max_book_speed_mps` (penetration explosion),
    or farther than `max_book_distance_m` from the world origin (flung away);
dropped: the book fell below its seated height by `drop_below_m`, or toppled (upright-axis dot
    product under `topple_upright_max_dot`);
grasp lost: while grasped, the book centre moved more than `drop_slip_m` from where it sat in the
    hand at the start (it slid or turned out of the fingers: bookrl.task.slip).
All thresholds are `env.fault` (conf/env/default.yaml).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from bookrl.config_fields import number, positive
from bookrl.task.slot_frame import TaskState


@dataclass(frozen=True)
class FaultThresholds:
    """env.fault: the config node itself (bookrl.config_schema), each field with its range."""

    max_book_speed_mps: float = positive()
    max_book_distance_m: float = positive()
    drop_slip_m: float = positive()
    drop_below_m: float = positive()
    topple_upright_max_dot: float = number(-1, 1, what="allowed: -1 <= topple_upright_max_dot <= 1 (a cosine)")

    @classmethod
    def from_cfg(cls, cfg) -> "FaultThresholds":
        return cls(**{k: float(cfg[k]) for k in cls.__dataclass_fields__})


class Terminations(NamedTuple):
    fault: np.ndarray  # (N,) bool
    dropped: np.ndarray  # (N,) bool, never with a fault
    grasp_lost: np.ndarray  # (N,) bool, never with a fault or a drop
    speed_mps: np.ndarray  # (N,) book speed over the last control step


def terminations(
    s: TaskState,
    state_finite: np.ndarray,
    prev_book_pos: np.ndarray,
    control_hz: float,
    slip: np.ndarray,
    grasped: np.ndarray,
    th: FaultThresholds,
) -> Terminations:
    """s: true-frame task state after the step; prev_book_pos: book centre before it (the speed comes
    from the displacement over the control step: no velocity query in the workers); slip: the book's
    in-hand slip after the step (m, bookrl.task.slip)."""
    speed = np.linalg.norm(s.book_pos - prev_book_pos, axis=1) * control_hz
    dist = np.linalg.norm(s.book_pos, axis=1)
    fault = ~state_finite | (speed > th.max_book_speed_mps) | (dist > th.max_book_distance_m)
    slipped = grasped & (slip > th.drop_slip_m)
    fell = (s.vertical < -th.drop_below_m) | (s.upright < th.topple_upright_max_dot)
    return Terminations(fault, fell & ~fault, slipped & ~fell & ~fault, speed)
