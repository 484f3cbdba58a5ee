"""Batched kinematics of the arm: forward kinematics, Jacobian and damped-least-squares IK.

pytorch-kinematics gives FK and the geometric Jacobian for all scenes in one call; the DLS update
and the joint-limit clamp on top of it are a few lines of linear algebra written here (the library's
own IK solvers restart from random seeds and do not take our per-step damping and clamp).
"""

from __future__ import annotations

import contextlib
import io
import os

import numpy as np
import pytorch_kinematics as pk
import torch

from bookrl.robot import RobotSpec


def _quiet_chain(urdf_path: str, tcp_link: str):
    with open(urdf_path, "rb") as fh:
        text = fh.read()
    # The URDF parser prints "Unknown tag" for <contact> and similar PyBullet-only tags; silence it.
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        chain = pk.build_serial_chain_from_urdf(text, tcp_link)
    return chain.to(dtype=torch.float64)


class Kinematics:
    def __init__(self, robot: RobotSpec, damping: float):
        """damping: the DLS lambda of the per-step IK (env.control.ik_damping)."""
        self.robot = robot
        self.chain = _quiet_chain(robot.urdf_path, robot.tcp_link)
        self.base = np.asarray(robot.base_position, dtype=np.float64)
        self.damping = float(damping)
        self.lower = robot.joint_lower
        self.upper = robot.joint_upper

    def fk_jacobian(self, q: np.ndarray):
        """q (N, dof) -> position (N,3), rotation (N,3,3) in the world, Jacobian (N,6,dof)."""
        qt = torch.as_tensor(np.ascontiguousarray(q), dtype=torch.float64)
        with torch.no_grad():
            J, T = self.chain.jacobian(qt, ret_eef_pose=True)
        T = T.numpy()
        return T[:, :3, 3] + self.base, T[:, :3, :3], J.numpy()

    def fk(self, q: np.ndarray):
        qt = torch.as_tensor(np.ascontiguousarray(q), dtype=torch.float64)
        with torch.no_grad():
            T = self.chain.forward_kinematics(qt).get_matrix().numpy()
        return T[:, :3, 3] + self.base, T[:, :3, :3]

    def dls_step(self, q, pos, rot, J, target_pos, target_rot, damping=None):
        """One damped-least-squares step from q toward the target pose, clamped to the joint limits."""
        lam = self.damping if damping is None else damping
        err = np.concatenate([target_pos - pos, rotation_error(rot, target_rot)], axis=1)  # (N,6)
        JJt = J @ np.transpose(J, (0, 2, 1)) + (lam**2) * np.eye(6)[None]
        dq = np.einsum("nji,nj->ni", J, np.linalg.solve(JJt, err[..., None])[..., 0])
        return np.clip(q + dq, self.lower, self.upper)

    def solve(self, q0, target_pos, target_rot, iterations: int, damping: float):
        """Full IK (start poses): `iterations` DLS steps with lambda `damping` from q0.
        Returns q, position error (m), rotation error (rad)."""
        q = np.array(q0, dtype=np.float64, copy=True)
        for _ in range(iterations):
            pos, rot, J = self.fk_jacobian(q)
            q = self.dls_step(q, pos, rot, J, target_pos, target_rot, damping=damping)
        pos, rot = self.fk(q)
        return q, np.linalg.norm(target_pos - pos, axis=1), np.linalg.norm(rotation_error(rot, target_rot), axis=1)


def rotation_error(rot, target_rot):
    """Axis-angle vector (world frame) rotating `rot` onto `target_rot`, batched."""
    R = target_rot @ np.transpose(rot, (0, 2, 1))
    v = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.linalg.norm(v, axis=1, keepdims=True)
    cos = np.clip((np.trace(R, axis1=1, axis2=2)[:, None] - 1.0) * 0.5, -1.0, 1.0)
    angle = np.arctan2(s, cos)
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-12), 1.0)
    return v * scale


def set_single_thread():
    """Batched IK is tiny linear algebra: one intra-op thread avoids contention with the workers."""
    torch.set_num_threads(int(os.environ.get("BOOKRL_TORCH_THREADS", "1")))
