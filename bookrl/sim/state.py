"""The per-scene state vector the workers write after every reset and control step."""

from __future__ import annotations


def state_size(dof: int) -> int:
    """Per-scene state vector: q (dof), fingers (2), book pos (3), quat (4), neighbour displacement (1),
    book contact maxima since reset (3: lateral overlap m, vertical overlap m, shelf force N)."""
    return dof + 2 + 3 + 4 + 1 + 3


class StateLayout:
    def __init__(self, dof: int):
        self.q = slice(0, dof)
        self.fingers = slice(dof, dof + 2)
        self.book_pos = slice(dof + 2, dof + 5)
        self.book_quat = slice(dof + 5, dof + 9)
        self.neigh_disp = dof + 9  # largest neighbour displacement since reset (dynamic mode), m
        self.contact = slice(dof + 10, dof + 13)  # BookContactProbe maxima since reset (zeros if not measured)
        self.size = state_size(dof)
