"""Facts about env.grasp.settle_s (bookrl/sim/scene.py): with it the episode starts with the book grasped and at
rest in the hand (the fingers squeezing, the arm holding its start joints), `from_tcp` records that settled grasp
and the in-hand slip counts from it; at 0 (the default) the episode starts with the fingers just touching."""

import numpy as np
import pytest

from bookrl.config_schema import validate
from bookrl.errors import BookRLError
from bookrl.factory import make_task
from bookrl.scenario import sample_scenarios
from bookrl.task.book_pose import book_in_tcp
from bookrl.task.slot_frame import quat_to_rot
from tests.conftest import make_cfg

SMALL = ["+experiment=nominal", "env.num_envs=2", "env.num_workers=0", "env.observation.book_pose=from_tcp"]
REST_SPEED_MPS = 2e-3  # a book at rest in the hand moves slower than this


def _start(settle_s: float):
    """A task reset to two broad-range rows with this settle; per scene (finger normal force N, book speed m/s)."""
    task = make_task(make_cfg(*SMALL, f"env.grasp.settle_s={settle_s}"))
    rows = sample_scenarios(task.cfg, 11, 2, 0.003, 1.0, "broad", task.robot.dof)
    obs = task.reset(None, rows)
    force, speed = [], []
    for scene in task.pool.local.scenes:
        c = scene.c
        force.append(sum(p[9] for p in c.getContactPoints(scene.book, scene.robot_body.body)))
        speed.append(np.linalg.norm(c.getBaseVelocity(scene.book)[0]))
    return task, obs, np.array(force), np.array(speed)


def test_settle_is_off_by_default():
    assert make_cfg().env.grasp.settle_s == 0.0


def test_without_settle_the_episode_starts_with_the_fingers_just_touching():
    task, _, force, _ = _start(0.0)
    try:
        assert np.all(force < 1.0), force
    finally:
        task.close()


def test_a_settled_start_has_the_book_squeezed_at_rest_and_from_tcp_and_slip_start_from_the_settled_grasp():
    task, obs, force, speed = _start(0.25)
    try:
        squeeze = 2 * task.robot.finger_force_n
        assert np.all(np.abs(force - squeeze) < 0.05 * squeeze), force  # both fingers press on the book
        assert np.all(speed < REST_SPEED_MPS), speed
        st = task.state
        true_in_hand = book_in_tcp(st[:, task.L.book_pos], quat_to_rot(st[:, task.L.book_quat]), task.tcp_pos, task.tcp_rot)
        seen_in_hand = book_in_tcp(task.seen_book.pos, task.seen_book.rot, task.tcp_pos, task.tcp_rot)
        for true, seen in zip(true_in_hand, seen_in_hand):
            np.testing.assert_allclose(seen, true, atol=1e-9)  # the recorded grasp is the settled one
        assert np.all(task.slip.now == 0.0)
    finally:
        task.close()


def test_a_negative_settle_is_refused_in_one_line():
    cfg = make_cfg(*SMALL, "env.grasp.settle_s=-0.1")
    with pytest.raises(BookRLError, match="settle_s"):
        validate(cfg)


def test_deployment_margin_is_deployment_with_a_settled_grasp_a_5_mm_hover_the_papers_fusion_and_both_release_rules():
    base, margin = make_cfg("+experiment=deployment"), make_cfg("+experiment=deployment_margin")
    assert (margin.env.grasp.settle_s, margin.env.grasp.hover_m) == (0.25, 0.005) and base.env.grasp.settle_s == 0.0
    assert not margin.env.control.forward_gate and margin.env.control.stuck_release.enabled
    assert margin.env.control.release_floor and not base.env.control.release_floor
    assert base.env.control.forward_gate and base.env.control.stuck_release.enabled  # the default physics' own
    for key in ("robot", "controller", "eval"):
        assert margin[key] == base[key]
    same = ("control_hz", "neighbours", "book", "observation", "shelf", "perturbation")
    assert all(margin.env[k] == base.env[k] for k in same)
