"""Rigid primitive bodies shared by the shelf and the book."""

from __future__ import annotations

from pathlib import Path

import pybullet as p

FAR_AWAY = (5.0, 5.0, -5.0)  # where bodies not in use wait (apart from everything, no contacts)
UNIT_CUBE_OBJ = Path(__file__).with_name("unit_cube.obj")


def box_shape_kwargs(half, box_contacts: str) -> dict:
    """createCollisionShape(Array) keywords of a box of half extents `half` (env.contact.box_contacts, one of
    bookrl.env_config.BOX_CONTACTS).

    box: Bullet's box primitive; box-box pairs go to its box-box detector, which makes contact points
    only once the boxes penetrate. sat_hull: the same box as a convex hull with polyhedral (SAT)
    features (a scaled unit-cube mesh, zero margin); hull-hull pairs are clipped face against face,
    which yields a manifold of several points that includes the separated ones within the contact
    breaking threshold, so a turning face has a contact row at its far end before it gets there.
    """
    if box_contacts == "box":
        return {"shapeType": p.GEOM_BOX, "halfExtents": list(half)}
    return {
        "shapeType": p.GEOM_MESH,
        "fileName": str(UNIT_CUBE_OBJ),
        "meshScale": [2 * h for h in half],
        "flags": p.URDF_INITIALIZE_SAT_FEATURES,
    }


def rigid_body(c, mass, col, vis, pos, static_maximal: bool, moving_maximal: bool = False) -> int:
    """A single-link body. Static ones (mass 0) as maximal-coordinate (rigid) bodies when static_maximal:
    the same contacts and bit-identical trajectories (tested), but stepSimulation skips them in the
    multibody pipeline (~9 % less CPU per step, measured; experiments/contact_fidelity/notes.md). Movable ones as rigid
    bodies when moving_maximal (env.contact.dynamic_maximal, the movable neighbours): Bullet's rigid-body
    solver, warm-started, instead of one-link multibodies (~2x cheaper, measured; docs/performance.md)."""
    maximal = static_maximal if mass == 0.0 else moving_maximal
    return c.createMultiBody(mass, col, vis, basePosition=list(pos), useMaximalCoordinates=maximal)


def box_body(
    c, half, pos, friction, static_maximal: bool, mass=0.0, rgba=(0.6, 0.45, 0.3, 1.0), box_contacts: str = "box"
) -> int:
    """A box of half extents `half` at `pos` with this lateral friction (box_contacts: box_shape_kwargs)."""
    col = c.createCollisionShape(**box_shape_kwargs(half, box_contacts))
    vis = c.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba))
    b = rigid_body(c, mass, col, vis, pos, static_maximal)
    c.changeDynamics(b, -1, lateralFriction=friction)
    finish_box_contacts(c, b, box_contacts)
    return b


def finish_box_contacts(c, body: int, box_contacts: str) -> None:
    """What a body built with box_shape_kwargs needs afterwards: a sat_hull box has no rounding margin
    (the hull is the box itself)."""
    if box_contacts == "sat_hull":
        c.changeDynamics(body, -1, collisionMargin=0.0)
