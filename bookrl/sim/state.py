"""The per-scene state vector the workers write after every reset and control step."""

from __future__ import annotations

from bookrl.sim.shelf_bodies import NEIGH_STATE_SIZE


def state_size(dof: int) -> int:
    """Per-scene state vector: q (dof), fingers (2), book pos (3), quat (4), the movable neighbours'
    measures (ShelfBodies.measure), book contact maxima since reset (3: lateral overlap m, vertical
    overlap m, shelf force N)."""
    return dof + 2 + 3 + 4 + NEIGH_STATE_SIZE + 3


class StateLayout:
    def __init__(self, dof: int):
        self.q = slice(0, dof)
        self.fingers = slice(dof, dof + 2)
        self.book_pos = slice(dof + 2, dof + 5)
        self.book_quat = slice(dof + 5, dof + 9)
        # Movable neighbours (ShelfBodies.measure; zeros with static ones): all of it, and its parts
        n0 = dof + 9
        self.neigh = slice(n0, n0 + NEIGH_STATE_SIZE)
        self.neigh_disp = n0  # largest neighbour displacement since reset, m
        self.neigh_tilt = n0 + 1  # largest neighbour tilt from upright now, rad
        self.neigh_off = n0 + 2  # neighbours knocked off the base board now
        self.gap_faces = slice(n0 + 3, n0 + 15)  # slot-side faces of the books left / right of the slot: point, normal
        c0 = n0 + NEIGH_STATE_SIZE
        self.contact = slice(c0, c0 + 3)  # BookContactProbe maxima since reset (zeros if not measured)
        self.size = state_size(dof)
