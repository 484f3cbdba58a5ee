"""The shelf of one condition as typed data: where the row's books, the target gap and the walls are.

`shelf_layout` lays out the neighbour row of a scenario row (bookrl.scenario) along world y;
`neighbour_rows` turns it into one placement record per neighbour book (NEIGHBOUR_DTYPE), the form
the scene workers receive through shared memory and place their bodies from (bookrl.sim.shelf_bodies).
No randomness here: everything comes from the scenario row and env.shelf.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bookrl.scenario import NUM_NEIGHBOURS

# env.neighbours: the row's books fixed, or movable (their bodies: bookrl.sim.shelf_bodies; judged: bookrl.task.verdict)
NEIGHBOUR_MODES = ("static", "dynamic")

# One neighbour book, as the scene places it (all float64; side is -1 left of the slot, +1 right of it).
NEIGHBOUR_DTYPE = np.dtype(
    [
        ("x_front_m", np.float64),  # world x of its front (mouth-side) face
        ("y_face_m", np.float64),  # world y of its slot-side face
        ("side", np.float64),  # -1: the slot lies at +y of this book; +1: at -y
        ("thickness_m", np.float64),
        ("height_m", np.float64),
        ("z_bottom_m", np.float64),  # world z of its bottom face (the base-board top)
    ]
)


@dataclass(frozen=True)
class ShelfLayout:
    """World-frame y positions of one condition's row (the row is centred on the robot, y = 0)."""

    neighbour_y_m: np.ndarray  # (NUM_NEIGHBOURS,) centres of the neighbour books
    slot_y_m: float  # centre of the target gap
    slot_width_m: float  # width of the target gap
    wall_faces_y_m: tuple[float, float]  # inner faces of the left and right side walls


def shelf_layout(row: dict, shelf_cfg) -> ShelfLayout:
    """Neighbour centres along the row of a scenario row; the target location moves with the slot index."""
    thick, gaps = row["neigh_thickness"], row["gaps"]
    edges = [0.0]  # left face of book 0 at 0, then alternate book / gap
    centres = []
    for j in range(NUM_NEIGHBOURS):
        centres.append(edges[-1] + thick[j] / 2)
        right = edges[-1] + thick[j]
        edges.append(right + (gaps[j] if j < len(gaps) else 0.0))
    total = edges[-1]
    shift = -total / 2
    centres = np.asarray(centres) + shift
    k = int(row["slot_index"])
    slot_left = centres[k] + thick[k] / 2
    slot_y = slot_left + gaps[k] / 2
    wall = float(shelf_cfg.wall_gap_m)
    return ShelfLayout(
        neighbour_y_m=centres,
        slot_y_m=float(slot_y),
        slot_width_m=float(gaps[k]),
        wall_faces_y_m=(shift - wall, total + shift + wall),
    )


def neighbour_rows(row: dict, layout: ShelfLayout, shelf_cfg) -> np.ndarray:
    """(NUM_NEIGHBOURS,) NEIGHBOUR_DTYPE records: books 0..slot_index left of the gap, the rest right of it."""
    thickness = np.asarray(row["neigh_thickness"], dtype=np.float64)
    side = np.where(np.arange(NUM_NEIGHBOURS) <= int(row["slot_index"]), -1.0, 1.0)
    out = np.zeros(NUM_NEIGHBOURS, dtype=NEIGHBOUR_DTYPE)
    out["x_front_m"] = shelf_cfg.mouth_x_m + np.asarray(row["neigh_recess"], dtype=np.float64)
    out["y_face_m"] = layout.neighbour_y_m - side * thickness / 2
    out["side"] = side
    out["thickness_m"] = thickness
    out["height_m"] = row["neigh_height"]
    out["z_bottom_m"] = shelf_cfg.board_top_z_m
    return out


def slot_frames(layouts: list[ShelfLayout], rows: dict, shelf_cfg):
    """Per condition: the true slot frame's origin (k, 3) (mouth, gap centre line, board top; axes =
    world) and the perceived one (origin, rotation (k, 3, 3)): the true frame moved by the row's slot
    perception errors e_lateral (m, along the row) and e_yaw (rad, about z)."""
    from scipy.spatial.transform import Rotation

    k = len(layouts)
    slot_y = np.array([lay.slot_y_m for lay in layouts])
    origin = np.stack([np.full(k, shelf_cfg.mouth_x_m), slot_y, np.full(k, shelf_cfg.board_top_z_m)], 1)
    est_origin = origin + np.stack([np.zeros(k), rows["e_lateral"], np.zeros(k)], 1)
    est_rot = Rotation.from_euler("z", rows["e_yaw"][:, None]).as_matrix()
    return origin, est_origin, est_rot
