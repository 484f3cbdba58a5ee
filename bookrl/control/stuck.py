"""Release a book that has stopped advancing though it is pushed (env.control.stuck_release; beyond the paper).

The paper's nominal releases once the leading face is at the release depth (115 mm) *and* the book is aligned
within its gates. A book that jams short of that depth, or whose perceived pose the in-hand slip has pushed out of
the gates, is then never released: the arm pushes on until the timeout (`stalled`) or until the book slides out of
the fingers (`grasp_lost`). With the book pose reconstructed from the TCP (`env.observation.book_pose=from_tcp`)
the slip itself is invisible, but its effect on the arm is not: the commanded TCP target runs ahead while the
measured TCP, and with it the perceived book, hardly moves.

The rule uses only that perceived state, as a robot has it: while grasped, once the perceived leading face is at
least `min_depth_m` deep, it releases when over the last `window_s` of control steps the fused forward command
added up to at least `min_push_m` and the perceived leading face advanced by less than `progress_ratio` of it.
The scripted release and the post-release push then seat the book as after any release. Measured effect:
experiments/deployment/results/stuck_release.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bookrl.config_fields import nonneg, number, positive, setting


@dataclass(frozen=True)
class StuckRelease:
    """env.control.stuck_release: the config node itself (bookrl.config_schema), each field with its range. A rule
    built from a config or a policy meta (`from_cfg`) is one switched on: off, there is none."""

    enabled: bool = setting()  # the rule is on
    window_s: float = positive()  # the window over which command and progress are compared (s)
    min_push_m: float = positive()  # the fused forward command over the window must add up to at least this (m)
    # stuck: the perceived leading face advanced by less than this fraction of the command
    progress_ratio: float = number(0.0, 1.0, lo_open=True, hi_open=True)
    min_depth_m: float = nonneg()  # perceived leading-face depth from which a stuck book is released (m)

    @classmethod
    def from_cfg(cls, c) -> "StuckRelease | None":
        """From env.control.stuck_release (or a policy meta's action.stuck_release); None when off or absent (configs
        and metas written before the rule existed)."""
        if c is None or not bool(c.get("enabled", False)):
            return None
        return cls(True, float(c["window_s"]), float(c["min_push_m"]), float(c["progress_ratio"]), float(c["min_depth_m"]))

    def as_dict(self) -> dict:
        return {"enabled": True, **{k: float(getattr(self, k)) for k in self.__dataclass_fields__ if k != "enabled"}}

    def window_steps(self, control_hz: float) -> int:
        return max(1, int(round(self.window_s * float(control_hz))))


class StuckDetector:
    """Per robot, the perceived leading-face depth and the fused forward command of the last `steps` control steps
    (one ring buffer for all robots: they step together; `count` says how many steps each has since its reset)."""

    def __init__(self, rule: StuckRelease, steps: int, n: int):
        self.rule, self.steps = rule, int(steps)
        self.depth = np.zeros((self.steps, n))
        self.push = np.zeros((self.steps, n))
        self.count = np.zeros(n, int)
        self.oldest = 0

    def reset(self, idx) -> None:
        self.count[idx] = 0

    def stuck(self, lead_depth: np.ndarray, grasped: np.ndarray) -> np.ndarray:
        """(N,) bool: grasped, deep enough, and over the full window pushed without advancing."""
        r = self.rule
        push = self.push.sum(axis=0)
        progress = lead_depth - self.depth[self.oldest]
        return (
            grasped
            & (self.count >= self.steps)
            & (lead_depth >= r.min_depth_m)
            & (push >= r.min_push_m)
            & (progress < r.progress_ratio * push)
        )

    def record(self, lead_depth: np.ndarray, forward_m: np.ndarray) -> None:
        """After this step's command: its perceived depth and its forward command replace the oldest step's."""
        self.depth[self.oldest] = lead_depth
        self.push[self.oldest] = forward_m
        self.oldest = (self.oldest + 1) % self.steps
        self.count += 1
