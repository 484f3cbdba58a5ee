"""The seated book's outline in a rendered scene: a visual-only wire box where the target book belongs."""

from __future__ import annotations


def add_seated_ghost(scene, centre, half, edge_m: float = 0.0015, rgba=(0.1, 0.85, 0.2, 1.0)) -> int:
    """A visual-only wire box (12 thin edges) where the seated book belongs; no collision shape."""
    import pybullet as p

    hx, hy, hz = (float(h) for h in half)
    r = edge_m
    halves, frames = [], []
    for sy in (-1, 1):
        for sz in (-1, 1):
            halves.append([hx, r, r])
            frames.append([0.0, sy * hy, sz * hz])
    for sx in (-1, 1):
        for sz in (-1, 1):
            halves.append([r, hy, r])
            frames.append([sx * hx, 0.0, sz * hz])
    for sx in (-1, 1):
        for sy in (-1, 1):
            halves.append([r, r, hz])
            frames.append([sx * hx, sy * hy, 0.0])
    c = scene.c
    vis = c.createVisualShapeArray(
        shapeTypes=[p.GEOM_BOX] * 12, halfExtents=halves, visualFramePositions=frames, rgbaColors=[list(rgba)] * 12
    )
    return c.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=vis, basePosition=[float(v) for v in centre]
    )


def seated_pose(task, i: int):
    """Centre and half extents of the target book seated in the true slot (slot frame = world axes)."""
    size = task.book_size[i]
    o = task.slot_origin[i]
    centre = (o[0] + task.seat_depth[i] - size[0] / 2, o[1], o[2] + size[2] / 2)
    return centre, size / 2
