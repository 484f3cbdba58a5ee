"""Facts about the floor (bookrl.sim.shelf_bodies): it catches what falls off the shelf and never touches the robot."""

import numpy as np
import pytest

from bookrl.factory import make_task
from bookrl.scenario import sample_scenarios
from tests.conftest import make_cfg


def easy_rows(cfg):
    """One unperturbed condition at 3 mm."""
    return sample_scenarios(cfg.env, 7, 1, 0.003, 0.0, "broad", 7)


def test_floor_catches_a_dropped_book_at_floor_height():
    cfg = make_cfg("+experiment=nominal", "env.num_envs=1", "env.num_workers=0")
    task = make_task(cfg)
    try:
        task.reset(None, easy_rows(cfg))
        scene = task.pool.local.scenes[0]
        c, book = scene.c, scene.book
        # behind the shelf (x > its back board), 0.5 m up, lying flat: its thickness axis (local y) vertical
        c.resetBasePositionAndOrientation(book, [1.2, 0.0, 0.5], c.getQuaternionFromEuler([np.pi / 2, 0, 0]))
        c.resetBaseVelocity(book, [0, 0, 0], [0, 0, 0])
        for _ in range(3 * int(cfg.env.physics_hz)):
            c.stepSimulation()
        pos, _ = c.getBasePositionAndOrientation(book)
        vel, _ = c.getBaseVelocity(book)
        assert pos[2] == pytest.approx(float(cfg.env.shelf.floor_z_m) + float(cfg.env.book.thickness_m) / 2, abs=0.002)
        assert np.linalg.norm(vel) < 0.01
    finally:
        task.close()


@pytest.mark.parametrize("robot", ["panda", "xarm7"])
def test_floor_never_touches_the_robot_in_its_workspace(robot):
    cfg = make_cfg("+experiment=nominal", "env.num_envs=1", "env.num_workers=0", f"robot={robot}")
    task = make_task(cfg)
    try:
        task.reset(None, easy_rows(cfg))
        scene = task.pool.local.scenes[0]
        c, arm, floor = scene.c, scene.robot_body.body, scene.shelf.floor
        assert c.getClosestPoints(floor, arm, 0.005, linkIndexB=-1)  # the base stands on the floor (fixed: no contact)
        for step in range(120):  # two seconds of the nominal insertion
            if step % 20 == 0:
                assert not c.getContactPoints(floor, arm)
                for link in range(c.getNumJoints(arm)):  # the moving links stay well clear of it
                    assert not c.getClosestPoints(floor, arm, 0.1, linkIndexB=link), (robot, link)
            task.step(np.zeros((1, 6)))
    finally:
        task.close()
