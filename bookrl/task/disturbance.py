"""Movable neighbours judged (env.neighbours=dynamic): disturbance, and the gap as it ends up. Pure numpy.

knocked off: a neighbour's centre fell below the base-board top or left the board's top face (counted by
    the scene, bookrl.sim.shelf_bodies.ShelfBodies.measure; geometry, no threshold);
toppled: a neighbour tilted more than `env.disturbance.topple_tilt_deg` from upright;
pushed away (only when `env.disturbance.max_displacement_mm` is set; null by default, so that pushing the
    neighbours aside to make room is allowed, as on a real shelf): a neighbour displaced farther than that;
final-gap containment: every corner of the book lies on the gap side of the slot-side face plane of both
    books adjacent to the slot, in their poses now, within the paper's lateral tolerance
    (env.success.lateral_tolerance_m). With fixed neighbours those planes are the original slot bounds
    y = +-slot_width / 2, and the margin is the paper's lateral margin (tested).
The book's corners (book_corners) also give the height of its lowest corner above the base board (lowest_corner_z,
printed per step by tools/slip_trace.py: below zero in front of the board, the book can catch the board's edge).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from bookrl.config_fields import number, positive
from bookrl.task.slot_frame import TaskState

# The 8 corners of a box in units of its half extents.
_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)


class NeighboursNow(NamedTuple):
    """What the scenes measured of their movable neighbours after a step (zeros with fixed ones)."""

    disp: np.ndarray  # (N,) largest displacement since the episode started, m
    tilt: np.ndarray  # (N,) largest tilt from upright, rad
    knocked_off: np.ndarray  # (N,) how many are off the base board
    faces: np.ndarray  # (N, 2, 6) the gap faces in the true slot frame (slot_frame_faces)


@dataclass(frozen=True)
class DisturbanceThresholds:
    """env.disturbance (conf/env/default.yaml): the config node itself (bookrl.config_schema), with its ranges."""

    # a neighbour tilted more than this from upright has toppled
    topple_tilt_deg: float = number(0, 90, lo_open=True, what="allowed: 0 < topple_tilt_deg <= 90 (degrees)")
    # a neighbour displaced farther than this is disturbed (None: no limit)
    max_displacement_mm: float | None = positive("must be > 0 (mm), or null for no limit", default=None)

    @classmethod
    def from_cfg(cls, cfg) -> "DisturbanceThresholds":
        limit = cfg.get("max_displacement_mm")
        return cls(topple_tilt_deg=float(cfg["topple_tilt_deg"]), max_displacement_mm=None if limit is None else float(limit))


def disturbed(
    tilt_max_rad: np.ndarray, knocked_off_max: np.ndarray, th: DisturbanceThresholds, disp_max_m: np.ndarray | None = None
) -> np.ndarray:
    """(N,) bool: a neighbour was knocked off or toppled, or (with a displacement limit) pushed farther than it
    (the episode's largest tilt, knocked-off count and displacement)."""
    hit = (knocked_off_max > 0) | (tilt_max_rad > np.radians(th.topple_tilt_deg))
    if th.max_displacement_mm is not None and disp_max_m is not None:
        hit = hit | (disp_max_m * 1000.0 > th.max_displacement_mm)
    return hit


def book_corners(s: TaskState, book_size: np.ndarray) -> np.ndarray:
    """(N, 8, 3) the corners of each book in the frame of s (book_size (N, 3): depth, thickness, height)."""
    return s.book_pos[:, None, :] + np.einsum("nij,nkj->nki", s.book_rot, _CORNERS * (0.5 * book_size[:, None, :]))


def lowest_corner_z(s: TaskState, book_size: np.ndarray) -> np.ndarray:
    """(N,) height of each book's lowest corner in the true slot frame (z = 0 on the base board's top), m."""
    return book_corners(s, book_size)[:, :, 2].min(axis=1)


def gap_margin(s: TaskState, book_size: np.ndarray, faces: np.ndarray, tolerance_m: float) -> np.ndarray:
    """(N,) m, >= 0 when the book is inside the gap: the smallest signed distance of a book corner to the
    two face planes (positive on the gap side), plus the tolerance.

    s: true-slot-frame task state; book_size (N, 3); faces (N, 2, 6): per slot-side face a point on it and its
    unit normal into the gap, in the true slot frame (axes = world, so a world normal serves as it is).
    """
    corners = book_corners(s, book_size)
    point, normal = faces[:, :, None, :3], faces[:, :, None, 3:]
    dist = np.sum((corners[:, None, :, :] - point) * normal, axis=-1)  # (N, face, corner)
    return dist.min(axis=(1, 2)) + tolerance_m


def slot_frame_faces(world_faces: np.ndarray, slot_origin: np.ndarray) -> np.ndarray:
    """(N, 2, 6) gap faces in the true slot frame from the scenes' (N, 12) world-frame ones (StateLayout.gap_faces:
    point, normal of the face left then right of the slot); the true frame's axes are the world's."""
    faces = np.asarray(world_faces, dtype=np.float64).reshape(-1, 2, 6).copy()
    faces[:, :, :3] -= slot_origin[:, None, :]
    return faces


def original_faces(slot_width: np.ndarray) -> np.ndarray:
    """(N, 2, 6) the slot's own bounds as gap faces in the slot frame: y = -w/2 facing +y, y = +w/2 facing -y."""
    n = len(slot_width)
    faces = np.zeros((n, 2, 6))
    faces[:, 0, 1], faces[:, 0, 4] = -0.5 * slot_width, 1.0
    faces[:, 1, 1], faces[:, 1, 4] = 0.5 * slot_width, -1.0
    return faces
