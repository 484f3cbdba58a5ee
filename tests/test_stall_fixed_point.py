"""bookrl.sim.fingerprint (experiments/stalls/stall_fixed_point.py): the same world, the same fingerprint; any
motion changes it."""

import pybullet as p
from pybullet_utils import bullet_client


def _world():
    c = bullet_client.BulletClient(connection_mode=p.DIRECT)
    c.setGravity(0, 0, -9.81)
    c.createMultiBody(0, c.createCollisionShape(p.GEOM_BOX, halfExtents=[1, 1, 0.05]))
    box = c.createMultiBody(0.5, c.createCollisionShape(p.GEOM_BOX, halfExtents=[0.05] * 3), basePosition=[0, 0, 0.2])
    return c, box


def test_the_same_world_gives_the_same_fingerprint_and_a_falling_box_changes_it():
    from bookrl.sim.fingerprint import scene_fingerprint

    (a, box), (b, _) = _world(), _world()
    try:
        assert scene_fingerprint(a) == scene_fingerprint(b)
        a.stepSimulation()
        b.stepSimulation()
        assert scene_fingerprint(a) == scene_fingerprint(b)  # deterministic: the same step, the same state
        before = scene_fingerprint(a)
        a.stepSimulation()
        assert scene_fingerprint(a) != before  # the box falls
        a.resetBaseVelocity(box, [0, 0, 0], [0, 0, 0])
        b.stepSimulation()
        assert scene_fingerprint(a) != scene_fingerprint(b)  # a velocity alone differs
    finally:
        a.disconnect()
        b.disconnect()
