"""Contact fidelity of the target book, measured in the simulator (not observed by any controller).

After every physics substep the book's contact manifold is read once: for each contact with a body
that is not the robot, the penetration depth (-contactDistance) and the normal force. A contact is
*lateral* (a neighbour book or a side wall) when its normal is mostly along the row (|n_y| > 0.7)
and *vertical* (the base board) when it is mostly along z (|n_z| > 0.7). Kept per episode: the
deepest lateral and vertical overlap and the peak total normal force the shelf exerts on the book.

Bullet runs collision detection at the start of each stepSimulation, so the manifold read after
substep k describes the world after substep k-1: reading after every substep covers every physics
state of the episode (the last one is read at the next control step or not at all).
"""

from __future__ import annotations

import numpy as np

LATERAL_NORMAL_MIN = 0.7  # |n_y| of a lateral contact (neighbour books, side walls)
VERTICAL_NORMAL_MIN = 0.7  # |n_z| of a vertical contact (base board)

# getContactPoints tuple fields (pybullet docs)
_BODY_B, _NORMAL_ON_B, _DISTANCE, _NORMAL_FORCE = 2, 7, 8, 9


class BookContactProbe:
    """Per-episode maxima of the book's contacts with everything but the robot."""

    def __init__(self, client, book: int, robot: int):
        self.c, self.book, self.robot = client, book, robot
        self.reset()

    def reset(self):
        self.lateral_m = 0.0  # deepest lateral overlap (m)
        self.vertical_m = 0.0  # deepest vertical overlap (m)
        self.force_n = 0.0  # peak total normal force of the shelf on the book (N)

    def sample(self):
        lateral, vertical, force = self.lateral_m, self.vertical_m, 0.0
        for pt in self.c.getContactPoints(bodyA=self.book):
            if pt[_BODY_B] == self.robot:
                continue
            depth = -pt[_DISTANCE]
            n = pt[_NORMAL_ON_B]
            if abs(n[1]) > LATERAL_NORMAL_MIN:
                lateral = max(lateral, depth)
            elif abs(n[2]) > VERTICAL_NORMAL_MIN:
                vertical = max(vertical, depth)
            force += pt[_NORMAL_FORCE]
        self.lateral_m, self.vertical_m = lateral, vertical
        self.force_n = max(self.force_n, force)

    def write(self, out: np.ndarray):
        out[:] = (self.lateral_m, self.vertical_m, self.force_n)
