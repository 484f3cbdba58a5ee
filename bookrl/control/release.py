"""The scripted release (phase 0.5, bookrl.task.phase): open, retreat, reclose. Pure numpy.

Shared by the simulation (bookrl.insertion) and the deployment runtime (bookrl.runtime), so both
run exactly the same sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bookrl.task.phase import PHASE_GRASPED, PHASE_POST, PHASE_RELEASE  # noqa: F401  (re-exported)

GRIP_HOLD, GRIP_OPEN, GRIP_CLOSE = 0, 1, 2  # gripper command per scene and control step
GRIPPER_COMMANDS = ("hold", "open", "close")  # names, indexed by the codes above


@dataclass(frozen=True)
class ReleaseScript:
    open_steps: int
    retreat_steps: int
    close_steps: int
    retreat_m: float

    @classmethod
    def from_cfg(cls, rel, control_hz: float) -> "ReleaseScript":
        """rel: open_s, retreat_s, retreat_m, close_s (seconds / metres) -> control-step counts."""
        steps = lambda s: max(1, int(round(float(s) * control_hz)))  # noqa: E731
        return cls(steps(rel["open_s"]), steps(rel["retreat_s"]), steps(rel["close_s"]), float(rel["retreat_m"]))

    @property
    def total_steps(self) -> int:
        return self.open_steps + self.retreat_steps + self.close_steps

    def command(self, phase: np.ndarray, timer: np.ndarray):
        """Per scene: (in_release mask, scripted forward increment in m, gripper code)."""
        in_rel = phase == PHASE_RELEASE
        opening = in_rel & (timer < self.open_steps + self.retreat_steps)
        retreating = in_rel & (timer >= self.open_steps) & (timer < self.open_steps + self.retreat_steps)
        dx = np.where(retreating, -self.retreat_m / self.retreat_steps, 0.0)
        grip = np.where(phase == PHASE_GRASPED, GRIP_HOLD, GRIP_CLOSE)
        grip = np.where(opening, GRIP_OPEN, grip)
        return in_rel, dx, grip

    def advance(self, phase: np.ndarray, timer: np.ndarray, in_rel: np.ndarray) -> None:
        """After the step: count release steps; the script's end starts post-release seating (in place)."""
        timer += in_rel.astype(timer.dtype)
        phase[in_rel & (timer >= self.total_steps)] = PHASE_POST
