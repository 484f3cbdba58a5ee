"""Start of an episode: where the book is in the hand, where the hand is, which joint angles reach it.

A condition's start (scenario row) is planned in the robot's *perceived* slot frame: the book
stands `env.start.standoff_m` before the mouth, `env.grasp.hover_m` above the board, moved by the
row's start perturbations; the tool follows from the grasp (the book's rear face
`env.grasp.rear_face_behind_tcp_m` behind the TCP, moved by the row's grasp perturbations). Joint
angles come from a few DLS iterations seeded from a table of solutions across the row, then the
row's joint noise; the book is finally placed from the tool pose those joints actually reach.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from bookrl.errors import require
from bookrl.kinematics import Kinematics
from bookrl.robot import RobotSpec, tool_rotation

# IK seed table: nominal start poses at this many lateral positions across the row (world y).
SEED_TABLE_HALF_SPAN_M = 0.30
SEED_TABLE_POINTS = 61
SEED_TABLE_IK_ITERATIONS = 200
START_IK_ITERATIONS = 4  # from the interpolated seed to the condition's start pose
REACH_MAX_POS_ERR_M = 1e-3  # the seed table must reach every nominal start pose this well ...
REACH_MAX_ROT_ERR_RAD = 1e-2  # ... and this well in rotation


class StartPose(NamedTuple):
    q: np.ndarray  # (k, dof) joint angles
    book_pos: np.ndarray  # (k, 3) world
    book_rot: np.ndarray  # (k, 3, 3) world
    book_in_tcp: np.ndarray  # (k, 3) book centre in the TCP frame (grasp-loss detection)


class StartPosePlanner:
    def __init__(self, robot: RobotSpec, kin: Kinematics, env_cfg):
        self.robot, self.kin, self.cfg = robot, kin, env_cfg
        self.damping = float(env_cfg.control.start_ik_damping)
        # Book axes in the TCP frame for the nominal grasp (book upright, depth along the approach).
        self.book_axes_in_tcp = tool_rotation(robot).T
        self._seed_table()

    def _seed_table(self):
        """IK solutions of the nominal start pose across the row (start-pose IK then needs few iterations)."""
        sh, book = self.cfg.shelf, self.cfg.book
        self.table_y = np.linspace(-SEED_TABLE_HALF_SPAN_M, SEED_TABLE_HALF_SPAN_M, SEED_TABLE_POINTS)
        m = len(self.table_y)
        bx = -float(self.cfg.start.standoff_m) - float(book.depth_m) / 2
        bz = float(book.height_m) / 2 + float(self.cfg.grasp.hover_m)
        book_pos = np.stack([np.full(m, sh.mouth_x_m + bx), self.table_y, np.full(m, sh.board_top_z_m + bz)], 1)
        tcp_pos, tcp_rot = self.tcp_from_book(
            book_pos, np.tile(np.eye(3), (m, 1, 1)), np.zeros((m, 3)), np.full(m, float(book.depth_m))
        )
        q, pos_err, rot_err = self.kin.solve(
            np.tile(self.robot.ready_q, (m, 1)), tcp_pos, tcp_rot, SEED_TABLE_IK_ITERATIONS, self.damping
        )
        require(
            float(pos_err.max()) < REACH_MAX_POS_ERR_M and float(rot_err.max()) < REACH_MAX_ROT_ERR_RAD,
            f"robot '{self.robot.name}' cannot reach the pre-insertion pose (IK error {pos_err.max() * 1000:.1f} mm)",
        )
        self.table_q = q

    def book_in_tcp(self, grasp, depth):
        """grasp (k,3) = [depth offset, vertical offset, in-hand pitch], depth (k,) book depths (m)
        -> book position/rotation in the TCP frame (the rear face a fixed distance behind the TCP)."""
        a = np.asarray(depth) / 2 - float(self.cfg.grasp.rear_face_behind_tcp_m) + grasp[:, 0]
        up = self.book_axes_in_tcp[:, 2]  # world up in the TCP frame (+-x)
        pos = np.stack([up[0] * grasp[:, 1], np.zeros(len(grasp)), a], 1)
        # In-hand pitch: rotation about the finger axis, same sense as a pitch of the book in the slot frame.
        pitch = Rotation.from_euler("y", grasp[:, 2:3]).as_matrix()
        return pos, self.book_axes_in_tcp @ pitch

    def tcp_from_book(self, book_pos, book_rot, grasp, depth):
        p_tb, r_tb = self.book_in_tcp(grasp, depth)
        tcp_rot = book_rot @ np.transpose(r_tb, (0, 2, 1))
        return book_pos - np.einsum("nij,nj->ni", tcp_rot, p_tb), tcp_rot

    def plan(self, rows: dict, est_origin: np.ndarray, est_rot: np.ndarray) -> StartPose:
        """Start poses of k conditions (scenario rows) in their perceived slot frames (origin, axes)."""
        env, size = self.cfg, rows["book_size"]
        bx = -float(env.start.standoff_m) - size[:, 0] / 2 + rows["p_depth"]
        by = rows["p_lateral"]
        bz = size[:, 2] / 2 + float(env.grasp.hover_m) + rows["p_vertical"]
        book_rot = est_rot @ Rotation.from_euler("ZYX", np.stack([rows["p_yaw"], rows["p_pitch"], rows["p_roll"]], 1)).as_matrix()
        book_pos = est_origin + np.einsum("nij,nj->ni", est_rot, np.stack([bx, by, bz], 1))
        grasp = np.stack([rows["g_depth"], rows["g_vertical"], rows["g_pitch"]], 1)
        tcp_pos, tcp_rot = self.tcp_from_book(book_pos, book_rot, grasp, size[:, 0])
        seed_q = np.stack([np.interp(tcp_pos[:, 1], self.table_y, self.table_q[:, j]) for j in range(self.robot.dof)], 1)
        q, _, _ = self.kin.solve(seed_q, tcp_pos, tcp_rot, START_IK_ITERATIONS, self.damping)
        q = np.clip(q + rows["joint_noise"], self.robot.joint_lower, self.robot.joint_upper)
        # Joint noise moves the tool; the book stays in the hand, so place it from the actual tool pose.
        tcp_pos, tcp_rot = self.kin.fk(q)
        p_tb, r_tb = self.book_in_tcp(grasp, size[:, 0])
        return StartPose(q, tcp_pos + np.einsum("nij,nj->ni", tcp_rot, p_tb), tcp_rot @ r_tb, p_tb)
