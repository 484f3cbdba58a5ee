"""What a scene is reset to: one typed record per scene, and its batched form for the pool.

The task computes all of it (bookrl.insertion); the scene only places bodies. The batched form
travels to the workers through shared memory, one array per field (setup_fields gives the layout).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from bookrl.scenario import NUM_NEIGHBOURS
from bookrl.shelf import NEIGHBOUR_DTYPE


def settle_substeps(env_cfg) -> int:
    """Physics substeps the grasp settles for at reset (env.grasp.settle_s at env.physics_hz; 0 = none). The
    scene runs them and the task reads them (a settled episode measures slip from where the book came to rest)."""
    return int(round(float(env_cfg["grasp"]["settle_s"]) * float(env_cfg["physics_hz"])))


@dataclass(frozen=True)
class SceneSetup:
    """One scene's episode: robot start, book pose and properties, the shelf row around the slot."""

    q0: np.ndarray  # (dof,) arm joint positions, rad
    book_pos_m: np.ndarray  # (3,) book centre, world frame
    book_quat: np.ndarray  # (4,) book orientation, xyzw
    book_size_m: np.ndarray  # (3,) depth (insertion axis), thickness (grasp axis), height
    book_mass_kg: float
    book_friction: float  # PyBullet lateralFriction of the book
    neighbours: np.ndarray  # (NUM_NEIGHBOURS,) bookrl.shelf.NEIGHBOUR_DTYPE records
    wall_faces_y_m: np.ndarray  # (2,) inner faces of the side walls, world y


@dataclass(frozen=True)
class SceneSetups:
    """SceneSetup of k scenes: every field with a leading dimension k (the masked scenes, in order)."""

    q0: np.ndarray
    book_pos_m: np.ndarray
    book_quat: np.ndarray
    book_size_m: np.ndarray
    book_mass_kg: np.ndarray
    book_friction: np.ndarray
    neighbours: np.ndarray
    wall_faces_y_m: np.ndarray


def setup_fields(dof: int) -> dict:
    """Shared-memory layout of a SceneSetup: field name -> (per-scene shape, dtype)."""
    return {
        "q0": ((dof,), np.float64),
        "book_pos_m": ((3,), np.float64),
        "book_quat": ((4,), np.float64),
        "book_size_m": ((3,), np.float64),
        "book_mass_kg": ((), np.float64),
        "book_friction": ((), np.float64),
        "neighbours": ((NUM_NEIGHBOURS,), NEIGHBOUR_DTYPE),
        "wall_faces_y_m": ((2,), np.float64),
    }


SETUP_NAMES = tuple(f.name for f in fields(SceneSetup))  # the same in SceneSetups and setup_fields (tested)


def write_setups(arrays: dict, idx: np.ndarray, setups: SceneSetups) -> None:
    """Scatter the batch into the shared arrays at rows idx."""
    for name in SETUP_NAMES:
        arrays[name][idx] = getattr(setups, name)


def read_setup(arrays: dict, i: int) -> SceneSetup:
    """Scene i's setup from the shared arrays (views, not copies: read before the next reset)."""
    return SceneSetup(**{name: arrays[name][i] for name in SETUP_NAMES})
