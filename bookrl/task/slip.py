"""In-hand slip: how far the book has moved in the hand since the start of its episode. Pure numpy.

Measured after every control step on the true book pose (the simulator's; a `from_tcp` observation never sees
it). A slip past `env.fault.drop_slip_m` ends the episode as `grasp_lost` (bookrl.task.terminations); its growth
is penalised by `env.reward.slip_per_mm` (bookrl.task.reward); the episode's largest is the results field
`max_slip_mm`.
"""

from __future__ import annotations

import numpy as np

from bookrl.task.slot_frame import TaskState


def book_in_hand(s: TaskState, tcp_rot: np.ndarray) -> np.ndarray:
    """(N, 3) the book centre in the TCP frame (m)."""
    return np.einsum("nji,nj->ni", tcp_rot, s.tool_to_book)


def in_hand_slip(s: TaskState, tcp_rot: np.ndarray, grasp_offset: np.ndarray, grasped: np.ndarray) -> np.ndarray:
    """(N,) how far the book centre has moved in the TCP frame from grasp_offset (m, where it sat at the start);
    0 where the book is no longer grasped."""
    return np.where(grasped, np.linalg.norm(book_in_hand(s, tcp_rot) - grasp_offset, axis=1), 0.0)


class InHandSlip:
    """Per scene: where the book sat in the hand at the start (offset, TCP frame), the slip after the last step
    (now), before it (prev) and the episode's largest while grasped (max), all in m."""

    def __init__(self, n: int):
        self.offset = np.zeros((n, 3))
        self.prev, self.now, self.max = np.zeros(n), np.zeros(n), np.zeros(n)

    def reset(self, idx, offset, s: TaskState, tcp_rot, grasped) -> None:
        """Scenes idx start an episode with the book at `offset` in the hand (s, tcp_rot: every scene's state;
        offset None: where the book sits in the hand now, e.g. after the grasp settled)."""
        self.offset[idx] = book_in_hand(s, tcp_rot)[idx] if offset is None else offset
        slip = in_hand_slip(s, tcp_rot, self.offset, grasped)
        self.prev[idx] = self.now[idx] = self.max[idx] = slip[idx]

    def update(self, s: TaskState, tcp_rot, grasped) -> np.ndarray:
        """After a step: the slip now (and prev, max moved on)."""
        self.prev = self.now
        self.now = in_hand_slip(s, tcp_rot, self.offset, grasped)
        self.max = np.fmax(self.max, self.now)  # a blown-up (NaN) scene keeps its last largest slip
        return self.now
