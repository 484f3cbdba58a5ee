"""The paper's 12-D observation (SPEC table): geometric quantities over their scales, clipped to [-1, 1].

Running normalisation (VecNormalize-like) is applied afterwards by the TorchRL transform stack.
"""

from __future__ import annotations

import numpy as np

from bookrl.task.slot_frame import TaskState

OBS_DIM = 12
DEPTH_SCALE_M = 0.08
LATERAL_SCALE_M = 0.05
VERTICAL_SCALE_M = 0.05
YAW_SCALE_RAD = np.radians(30.0)
TOOL_BOOK_SCALE_M = 0.25
# Column names, the scale each is divided by and its unit (policy_meta.json carries these).
OBS_NAMES = (
    "phase",
    "insertion_depth",
    "remaining_depth",
    "lateral_error",
    "vertical_error",
    "yaw_error",
    "tool_to_book_x",
    "tool_to_book_y",
    "tool_to_book_z",
    "gripper_opening",
    "spine_x",
    "spine_y",
)
OBS_SCALES = (
    1.0,
    DEPTH_SCALE_M,
    DEPTH_SCALE_M,
    LATERAL_SCALE_M,
    VERTICAL_SCALE_M,
    float(YAW_SCALE_RAD),
    TOOL_BOOK_SCALE_M,
    TOOL_BOOK_SCALE_M,
    TOOL_BOOK_SCALE_M,
    1.0,
    1.0,
    1.0,
)
OBS_SCALE_UNITS = ("-", "m", "m", "m", "m", "rad", "m", "m", "m", "-", "-", "-")
OBS_CLIP = 1.0  # every column is clipped to [-OBS_CLIP, OBS_CLIP] after scaling


def observation(s: TaskState, phase: np.ndarray, opening: np.ndarray, seat_depth_m: np.ndarray) -> np.ndarray:
    """phase in {0, 0.5, 1}; opening = gripper opening normalised to [0, 1]; seat_depth = target lead depth."""
    obs = np.empty((phase.shape[0], OBS_DIM), dtype=np.float64)
    obs[:, 0] = phase
    obs[:, 1] = s.lead_depth / DEPTH_SCALE_M
    obs[:, 2] = (seat_depth_m - s.lead_depth) / DEPTH_SCALE_M
    obs[:, 3] = s.lateral / LATERAL_SCALE_M
    obs[:, 4] = s.vertical / VERTICAL_SCALE_M
    obs[:, 5] = s.yaw / YAW_SCALE_RAD
    obs[:, 6:9] = s.tool_to_book / TOOL_BOOK_SCALE_M
    obs[:, 9] = opening
    obs[:, 10:12] = s.spine
    return np.clip(obs, -OBS_CLIP, OBS_CLIP)
