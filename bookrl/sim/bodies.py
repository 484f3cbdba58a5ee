"""Rigid primitive bodies shared by the shelf and the book."""

from __future__ import annotations

import pybullet as p

FAR_AWAY = (5.0, 5.0, -5.0)  # where bodies not in use wait (apart from everything, no contacts)


def rigid_body(c, mass, col, vis, pos, static_maximal: bool) -> int:
    """A single-link body. Static ones (mass 0) as maximal-coordinate (rigid) bodies when static_maximal:
    the same contacts and bit-identical trajectories (tested), but stepSimulation skips them in the
    multibody pipeline (~9 % less CPU per step, measured; docs/contact_fidelity.md)."""
    maximal = mass == 0.0 and static_maximal
    return c.createMultiBody(mass, col, vis, basePosition=list(pos), useMaximalCoordinates=maximal)


def box_body(c, half, pos, friction, static_maximal: bool, mass=0.0, rgba=(0.6, 0.45, 0.3, 1.0)) -> int:
    """A box of half extents `half` at `pos` with this lateral friction."""
    col = c.createCollisionShape(p.GEOM_BOX, halfExtents=list(half))
    vis = c.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba))
    b = rigid_body(c, mass, col, vis, pos, static_maximal)
    c.changeDynamics(b, -1, lateralFriction=friction)
    return b
