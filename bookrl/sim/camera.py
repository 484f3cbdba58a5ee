"""Shelf-side camera of one scene (PyBullet's software renderer; visuals need env.visuals=true)."""

from __future__ import annotations

import numpy as np
import pybullet as p

FOV_DEG = 50.0
NEAR_M, FAR_M = 0.02, 5.0
# Default target: just in front of the mouth, above the base board.
TARGET_BEFORE_MOUTH_M, TARGET_ABOVE_BOARD_M = 0.02, 0.12


def render(c, shelf_cfg: dict, width=320, height=240, target=None, distance=0.75, yaw=-60.0, pitch=-25.0):
    """RGB image (height, width, 3) uint8 looking at target (world, m) from distance (m), yaw/pitch (deg)."""
    if target is None:
        sh = shelf_cfg
        target = (sh["mouth_x_m"] - TARGET_BEFORE_MOUTH_M, 0.0, sh["board_top_z_m"] + TARGET_ABOVE_BOARD_M)
    view = c.computeViewMatrixFromYawPitchRoll(target, distance, yaw, pitch, 0.0, 2)
    proj = c.computeProjectionMatrixFOV(FOV_DEG, width / height, NEAR_M, FAR_M)
    img = c.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER)
    rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (height, width, 4))
    return rgba[:, :, :3].copy()
