"""Commanded TCP pose: accumulates task-space increments, never leads the measured pose too far."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bookrl.kinematics import rotation_error


def apply_increment(tgt_pos, tgt_rot, delta_m, d_yaw, d_pitch, frame_rot):
    """Translate along the slot axes; rotate about slot z (yaw) then slot y (pitch), about the TCP.

    frame_rot (N,3,3): slot axes in the world. Targets are kept in the world frame.
    """
    rz = Rotation.from_euler("z", np.asarray(d_yaw)[:, None]).as_matrix()
    ry = Rotation.from_euler("y", np.asarray(d_pitch)[:, None]).as_matrix()
    Ft = np.transpose(frame_rot, (0, 2, 1))
    rot_w = frame_rot @ ry @ rz @ Ft
    return tgt_pos + np.einsum("nij,nj->ni", frame_rot, delta_m), rot_w @ tgt_rot


def clamp_lead(tgt_pos, tgt_rot, meas_pos, meas_rot, max_lead_m, max_lead_rad):
    """Anti wind-up: pull the target back onto a ball (and cone) around the measured pose."""
    d = tgt_pos - meas_pos
    dist = np.linalg.norm(d, axis=1, keepdims=True)
    tgt_pos = meas_pos + d * np.minimum(1.0, max_lead_m / np.maximum(dist, 1e-12))
    rv = rotation_error(meas_rot, tgt_rot)
    ang = np.linalg.norm(rv, axis=1, keepdims=True)
    over = ang[:, 0] > max_lead_rad
    if np.any(over):
        limited = rv[over] * (max_lead_rad / ang[over])
        tgt_rot = tgt_rot.copy()
        tgt_rot[over] = Rotation.from_rotvec(limited).as_matrix() @ meas_rot[over]
    return tgt_pos, tgt_rot


def reset_to_measured(tgt_pos, tgt_rot, meas_pos, meas_rot, rows) -> None:
    """In place: the commanded pose of `rows` (N bools) becomes the measured one (its lead on the arm is dropped)."""
    tgt_pos[rows] = meas_pos[rows]
    tgt_rot[rows] = meas_rot[rows]
