"""Facts about the neighbouring books: static (the paper) never move; dynamic (env.neighbours=dynamic) are
movable bodies of the configured mass that stand still until the book pushes them."""

import numpy as np
import pytest

from bookrl.factory import make_task
from bookrl.scenario import NUM_NEIGHBOURS, sample_scenarios
from bookrl.task.success import FAILURE_MODES
from tests.conftest import make_cfg, run_to_end


def make(mode):
    cfg = make_cfg("+experiment=nominal", "env.num_envs=2", "env.num_workers=0", f"env.neighbours={mode}")
    return cfg, make_task(cfg)


def pushing_rows(cfg):
    """Unperturbed, 3 mm clearance, the perceived slot 4 mm off to either side: the book runs into a neighbour."""
    rows = sample_scenarios(cfg.env, 7, 2, 0.003, 0.0, "broad", 7)
    rows["e_lateral"][:] = [0.004, -0.004]
    return rows


def neighbour_bodies(task):
    return [scene.shelf.dynamic for scene in task.pool.local.scenes]


@pytest.mark.slow
def test_dynamic_neighbours_are_bodies_that_stand_still_and_get_pushed():
    cfg, task = make("dynamic")
    try:
        rows = pushing_rows(cfg)
        task.reset(None, rows)
        mass = float(cfg.env.shelf.neighbour_mass_kg)
        assert len(task.pool.local.scenes) == 2
        for scene, bodies in zip(task.pool.local.scenes, neighbour_bodies(task)):
            assert len(bodies) == NUM_NEIGHBOURS
            assert all(scene.c.getDynamicsInfo(b, -1)[0] == pytest.approx(mass) for b in bodies)
        # Before the book reaches the mouth nothing touches the neighbours: they must not move by themselves
        # (no initial overlap with the back board, the side walls or each other).
        for _ in range(10):
            task.step(np.zeros((2, 6)))
        assert np.all(task.true_state.lead_depth < 0)
        assert task.state[:, task.L.neigh_disp].max() < 2e-4
        modes, steps, err = run_to_end(task, rows)
        assert not np.any(modes == FAILURE_MODES.index("physics_fault")), modes
        assert np.all(err["neighbour_disp_mm"] > 0.5), err["neighbour_disp_mm"]
        # A new episode builds fresh neighbours in place of the old ones.
        n_bodies = task.pool.local.scenes[0].c.getNumBodies()
        task.reset(None, rows)
        assert task.pool.local.scenes[0].c.getNumBodies() == n_bodies
        assert np.all(task.metrics()["neighbour_disp_mm"] == 0.0)
    finally:
        task.close()


def test_static_neighbours_never_move():
    cfg, task = make("static")
    try:
        rows = pushing_rows(cfg)
        task.reset(None, rows)
        scene = task.pool.local.scenes[0]
        pool = [b for side in scene.shelf.static.values() for b in side]
        assert all(scene.c.getDynamicsInfo(b, -1)[0] == 0.0 for b in pool)  # mass 0 = fixed
        before = [scene.c.getBasePositionAndOrientation(b) for b in pool]
        modes, steps, err = run_to_end(task, rows)
        assert np.all(err["neighbour_disp_mm"] == 0.0)
        assert [scene.c.getBasePositionAndOrientation(b) for b in pool] == before
        assert all(len(b) == 0 for b in neighbour_bodies(task))
    finally:
        task.close()


def test_dynamic_scene_rebuilt_after_many_resets_gives_the_same_episode(monkeypatch):
    """A dynamic-neighbour client is rebuilt every DYNAMIC_REBUILD_EVERY_RESETS resets (every one by default);
    the rebuilt world must play an episode exactly as the first world did."""
    from bookrl.sim import scene as scene_mod

    monkeypatch.setattr(scene_mod, "DYNAMIC_REBUILD_EVERY_RESETS", 2)
    cfg, task = make("dynamic")
    try:
        rows = pushing_rows(cfg)
        clients, finals = [], []
        for _ in range(3):  # the third reset rebuilds both clients
            task.reset(None, rows)
            clients.append(task.pool.local.scenes[0].c)
            for _ in range(60):
                task.step(np.zeros((2, 6)))
            finals.append(task.state.copy())
        assert clients[0] is clients[1] and clients[2] is not clients[1]
        assert task.state[:, task.L.neigh_disp].max() > 1e-4  # the neighbours were really pushed
        np.testing.assert_array_equal(finals[0], finals[1])
        np.testing.assert_array_equal(finals[1], finals[2])
    finally:
        task.close()


@pytest.mark.slow
def test_a_movable_window_moves_only_the_books_next_to_the_slot_and_rejects_a_zero_window():
    from bookrl.config_schema import validate
    from bookrl.errors import BookRLError

    cfg = make_cfg("+experiment=nominal", "env.num_envs=2", "env.num_workers=0", "env.neighbours=dynamic")
    cfg.env.shelf.movable_per_side = 2
    task = make_task(cfg)
    try:
        rows = pushing_rows(cfg)
        task.reset(None, rows)
        mass = float(cfg.env.shelf.neighbour_mass_kg)
        for scene in task.pool.local.scenes:
            shelf = scene.shelf
            left, right = shelf.gap_pair
            masses = [scene.c.getDynamicsInfo(b, -1)[0] for b in shelf.dynamic]
            movable = [j for j, m in enumerate(masses) if m > 0]
            window = [j for j in (left - 1, left, right, right + 1) if 0 <= j < len(masses)]
            assert movable == window  # two each side of the slot (where the row has them) ...
            assert all(masses[j] == pytest.approx(mass) for j in movable)
            assert all(m == 0.0 for j, m in enumerate(masses) if j not in movable)  # ... the rest fixed
        modes, _, err = run_to_end(task, rows)
        assert not np.any(modes == FAILURE_MODES.index("physics_fault")), modes
        assert np.all(err["neighbour_disp_mm"] > 0.5), err["neighbour_disp_mm"]  # the slot's neighbours still yield
    finally:
        task.close()
    with pytest.raises(BookRLError, match=r"env\.shelf\.movable_per_side=0"):
        validate(make_cfg("env.shelf.movable_per_side=0"), frozen_bank=False)


@pytest.mark.slow
def test_with_movable_neighbours_a_bank_row_gives_the_same_outcome_after_other_episodes_in_its_scene():
    """Row 243 of deploy_xarm7_3mm with the shipped deployment policy, in a fresh scene and after rows 59, 126 and
    198 in the same scene (its schedule in a 64-scene evaluation): the same episode. Without a client rebuilt for
    every episode it was seated alone and lost after those three (on the AMD AVX-512 machine, 2026-12-20)."""
    from bookrl import banks
    from bookrl.episodes import run_controller
    from bookrl.scenario import take

    cfg = make_cfg(
        "+experiment=deployment",
        "checkpoint=policies/deployment_xarm7_f508k.pt",
        "eval.bank=deploy_xarm7_3mm",
        "env.num_envs=1",
        "env.num_workers=0",
    )
    rows, _ = banks.load("deploy_xarm7_3mm", cfg.env, 7)
    alone = run_controller(cfg, take(rows, [243]), 1)[0]
    after = run_controller(cfg, take(rows, [59, 126, 198, 243]), 1)[-1]
    keys = ("failure_mode", "steps", "lead_depth_mm", "lateral_mm", "yaw_deg", "max_slip_mm", "neighbour_disp_mm")
    assert {k: after[k] for k in keys} == {k: alone[k] for k in keys}
