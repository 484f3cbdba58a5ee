"""The book pose the robot works with: the simulator's, or reconstructed from the measured TCP. Pure numpy.

`env.observation.book_pose` (conf/env/default.yaml) chooses it for the observation and the nominal
controller (everything that works in the perceived slot frame); success, failure classification
and reward always use the true pose.

- `true`: the simulator's book pose (what the Panda results use).
- `from_tcp`: what the paper's hardware sees (Sec. IV-E and Limitations). The grasp transform (the
  book's pose in the TCP frame) is recorded once, at the start of the episode; while the book is
  grasped (phase 0) its pose is the measured TCP pose composed with that transform, so in-hand
  slip is invisible. After release (phases 0.5 and 1) the robot has no book measurement at all: the
  pose stays frozen in the world where it was last reconstructed, on the last grasped control step
  (the state on which release was requested, before the fingers open).

Why frozen and not attached to the TCP after release: the scripted release opens and retreats the
hand 45 mm while the book stays in the slot, so a TCP-attached book would be seen leaving the slot;
in seating the closed gripper first closes a gap of about a centimetre before it touches the book,
and contact only ever pushes the book forward, so a rigid attachment would report progress before
contact and book motion whenever the tool moves back or sideways. A model of the push (fingertip
offset, contact, friction) is more than the robot knows. The frozen pose claims nothing that was
not measured: the remaining depth keeps its value at release and the nominal keeps pushing (its
step bounded, its lead over the measured TCP clamped) until the episode is ended by the success
check (in simulation, on the true pose; on a robot, the node's).
"""

from __future__ import annotations

import numpy as np

from bookrl.errors import require
from bookrl.task.slot_frame import quat_to_rot, rot_to_quat

BOOK_POSE_MODES = ("true", "from_tcp")


def book_pose_mode(value, key: str = "env.observation.book_pose") -> str:
    """'true' or 'from_tcp' from a config or policy-meta value (YAML's `true` is a boolean)."""
    mode = "true" if value is True or value == "true" else value
    shown = repr(value) if isinstance(value, str) else "false" if value is False else str(value)
    require(isinstance(mode, str) and mode in BOOK_POSE_MODES, f"{key}={shown} not allowed; allowed: true, from_tcp")
    return mode


def book_pose_of(env_cfg) -> str:
    """The book-pose mode of an env config (a config without env.observation, from before the key: 'true')."""
    return book_pose_mode((env_cfg.get("observation") or {}).get("book_pose", True))


def book_in_tcp(book_pos, book_rot, tcp_pos, tcp_rot):
    """(k, 3), (k, 3, 3): the book's pose in the TCP frame from world (or slot-frame) poses."""
    t = np.transpose(tcp_rot, (0, 2, 1))
    return np.einsum("nij,nj->ni", t, book_pos - tcp_pos), t @ book_rot


class PerceivedBook:
    """The book pose of N robots in the chosen mode; in `from_tcp`, the grasp transforms and the frozen poses."""

    def __init__(self, mode: str, n: int):
        self.mode = book_pose_mode(mode)
        self.pos_in_tcp, self.rot_in_tcp = np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1))
        self.pos, self.rot = np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1))

    def set_grasp(self, idx, pos_in_tcp, rot_in_tcp) -> None:
        """The grasp transform of robots idx (the calibration at the hand-off): book position / axes in the TCP frame."""
        self.pos_in_tcp[idx] = pos_in_tcp
        self.rot_in_tcp[idx] = rot_in_tcp

    def __call__(self, book_pos, book_quat, tcp_pos, tcp_rot, grasped, reset_idx=None):
        """(position, xyzw quaternion) of the book the robot works with, from the measured poses.

        `true` returns book_pos / book_quat themselves. `from_tcp` first records the grasp transform of the
        robots reset_idx from their measured poses (the scene just placed), then reconstructs the pose of
        the grasped robots from their TCP and keeps the last one of the others (released)."""
        if self.mode == "true":
            return book_pos, book_quat
        if reset_idx is not None:
            self.set_grasp(
                reset_idx,
                *book_in_tcp(book_pos[reset_idx], quat_to_rot(book_quat[reset_idx]), tcp_pos[reset_idx], tcp_rot[reset_idx]),
            )
        g = np.asarray(grasped, bool)
        self.pos[g] = tcp_pos[g] + np.einsum("nij,nj->ni", tcp_rot[g], self.pos_in_tcp[g])
        self.rot[g] = tcp_rot[g] @ self.rot_in_tcp[g]
        return self.pos.copy(), rot_to_quat(self.rot)
