"""The arm's position servo: per-joint torque caps that bound the wrench it can push with.

env.control.drive.wrench_limit (N, N m) and torque_floor_nm; gravity is compensated in the scene
(bookrl.sim.robot_body), so a cap limits only the task force.
"""

from __future__ import annotations

import numpy as np


def has_torque_caps(drive) -> bool:
    """Whether the servo runs under per-step torque caps (env.control.drive.wrench_limit set): the scene pool then
    needs them with every step, and its workers read them."""
    return drive["wrench_limit"] is not None


def servo_torque_caps(J: np.ndarray, drive) -> np.ndarray | None:
    """(N, dof) caps for the Jacobians J (N, 6, dof), or None for the robot's vendor limits.

    tau_j = sum_i |J_ij| w_i + floor: the torque joint j needs to produce the limiting wrench w along
    every task axis at once. A conservative (loose) bound: the arm can push at least w along each
    axis, and not much more than a few times w.
    """
    if not has_torque_caps(drive):
        return None
    return np.einsum("nij,i->nj", np.abs(J), np.asarray(drive.wrench_limit, float)) + float(drive.torque_floor_nm)
