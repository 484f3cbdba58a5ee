"""Task state in the slot frame.

Slot frame: origin on the shelf mouth plane, at the target gap's centre line, on the base-board top;
x from the mouth toward the back board, y along the row, z up. The true shelf is axis-aligned with
the world; the robot's *perceived* slot frame (what the controller and the observation use) may be
offset and yawed from it, so every function takes the frame as an origin and a rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class TaskState:
    lead_depth: np.ndarray  # leading face centre behind the mouth (m); negative before entering
    rear_depth: np.ndarray  # rear face centre behind the mouth (m)
    lateral: np.ndarray  # book centre y (m)
    vertical: np.ndarray  # book centre z minus its seated height (m): 0 = resting on the board
    yaw: np.ndarray  # book depth axis heading about z (rad)
    pitch: np.ndarray  # book rotation about y (rad), positive = leading end down
    upright: np.ndarray  # book height axis . world z
    y_min: np.ndarray  # lowest corner y (m)
    y_max: np.ndarray  # highest corner y (m)
    book_pos: np.ndarray  # (N,3) book centre in the slot frame
    book_rot: np.ndarray  # (N,3,3)
    tcp_pos: np.ndarray  # (N,3) TCP in the slot frame
    tcp_rot: np.ndarray  # (N,3,3)

    @property
    def tool_to_book(self) -> np.ndarray:
        return self.book_pos - self.tcp_pos

    @property
    def spine(self) -> np.ndarray:
        """Book depth axis projected on the shelf plane and normalised: (cos yaw, sin yaw)."""
        return np.stack([np.cos(self.yaw), np.sin(self.yaw)], axis=1)


def quat_to_rot(quat_xyzw: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(quat_xyzw).as_matrix()


def rot_to_quat(rot: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(rot).as_quat()


def seated_lead_depth(book_depth_m, seat_depth_m: float, default_book_depth_m: float):
    """Target leading-face depth of a book: seat_depth_m is the default book's; any other book is seated
    with its rear face where the default book's would be (success bounds the rear face, SPEC)."""
    return seat_depth_m + (np.asarray(book_depth_m, dtype=np.float64) - default_book_depth_m)


def task_state(book_pos_w, book_quat_w, tcp_pos_w, tcp_rot_w, slot_origin_w, book_size, frame_rot=None) -> TaskState:
    """Batched: world poses -> slot-frame task quantities. book_size (N,3) = depth, thickness, height.

    frame_rot (N,3,3): slot axes in the world (columns); None = axis-aligned.
    """
    Rw = quat_to_rot(book_quat_w)
    if frame_rot is None:
        R, c, tcp_pos, tcp_rot = Rw, book_pos_w - slot_origin_w, tcp_pos_w - slot_origin_w, tcp_rot_w
    else:
        Ft = np.transpose(frame_rot, (0, 2, 1))
        R = Ft @ Rw
        c = np.einsum("nij,nj->ni", Ft, book_pos_w - slot_origin_w)
        tcp_pos = np.einsum("nij,nj->ni", Ft, tcp_pos_w - slot_origin_w)
        tcp_rot = Ft @ tcp_rot_w
    half = 0.5 * book_size
    x_axis = R[:, :, 0]
    lead = c[:, 0] + x_axis[:, 0] * half[:, 0]
    rear = c[:, 0] - x_axis[:, 0] * half[:, 0]
    y_extent = np.sum(np.abs(R[:, 1, :]) * half, axis=1)
    return TaskState(
        lead_depth=lead,
        rear_depth=rear,
        lateral=c[:, 1],
        vertical=c[:, 2] - half[:, 2],
        yaw=np.arctan2(R[:, 1, 0], R[:, 0, 0]),
        pitch=np.arctan2(-R[:, 2, 0], np.hypot(R[:, 0, 0], R[:, 1, 0])),
        upright=R[:, 2, 2],
        y_min=c[:, 1] - y_extent,
        y_max=c[:, 1] + y_extent,
        book_pos=c,
        book_rot=R,
        tcp_pos=tcp_pos,
        tcp_rot=tcp_rot,
    )


def tool_yaw_pitch(tcp_rot: np.ndarray):
    """Heading of the tool's approach axis (z) in the slot frame: yaw about z, pitch about y."""
    a = tcp_rot[:, :, 2]
    return np.arctan2(a[:, 1], a[:, 0]), np.arctan2(-a[:, 2], np.hypot(a[:, 0], a[:, 1]))
