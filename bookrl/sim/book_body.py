"""The target book: a box (exact box-box contacts) or a convex hull with a margin, and where the
fingers just touch it."""

from __future__ import annotations

import numpy as np
import pybullet as p

from bookrl.sim.bodies import FAR_AWAY, box_body, rigid_body
from bookrl.sim.robot_body import RobotBody

BOOK_RGBA = (0.75, 0.12, 0.1, 1.0)
# Bisection steps of the touching finger position: the per-finger stroke (40-42.5 mm) / 2^18, about 0.16 um.
GRASP_BISECTION_STEPS = 18


def make_book(c, size, env_cfg: dict) -> int:
    """A new book body of size (depth, thickness, height) m, far away, with env.book's mass and friction
    and env.contact's shape and contact spring."""
    half = [size[0] / 2, size[1] / 2, size[2] / 2]
    contact, book = env_cfg["contact"], env_cfg["book"]
    static_maximal = bool(contact["static_maximal"])
    if contact["book_shape"] == "hull":
        # A convex hull of the box shrunk by the margin, with that margin: the same faces, edges
        # rounded by the margin, and GJK contacts that exist before touching (the box-box detector
        # makes none until the boxes penetrate).
        m = float(contact["book_margin_m"])
        inner = np.asarray(half) - m
        verts = [list(inner * (np.array(corner) * 2 - 1)) for corner in np.ndindex(2, 2, 2)]  # the 8 corners
        col = c.createCollisionShape(p.GEOM_MESH, vertices=verts)
        vis = c.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(BOOK_RGBA))
        body = rigid_body(c, book["mass_kg"], col, vis, FAR_AWAY, static_maximal)
        c.changeDynamics(body, -1, lateralFriction=book["lateral_friction"], collisionMargin=m)
    else:
        body = box_body(
            c,
            half,
            FAR_AWAY,
            book["lateral_friction"],
            static_maximal,
            mass=book["mass_kg"],
            rgba=BOOK_RGBA,
            box_contacts=contact["box_contacts"],
        )
    if contact["book_stiffness"] is not None:  # per-body contact spring: erp = dt k / (dt k + d), cfm = 1 / (dt k + d)
        c.changeDynamics(
            body, -1, contactStiffness=float(contact["book_stiffness"]), contactDamping=float(contact["book_damping"])
        )
    return body


def grasp_finger_q(c, robot: RobotBody, book: int, book_pos, book_quat) -> float:
    """Finger position at which the pads just touch the book at this pose (bisection on the contact distance)."""
    c.resetBasePositionAndOrientation(book, book_pos, book_quat)
    lo, hi = 0.0, robot.robot.finger_max_m
    for _ in range(GRASP_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        robot.set_fingers(mid)
        c.performCollisionDetection()
        touching = any(c.getClosestPoints(robot.body, book, 0.0, linkIndexA=j) for j in robot.finger_idx)
        lo, hi = (mid, hi) if touching else (lo, mid)
    return hi
