"""Facts about the task and the TorchRL env: nominal equivalence, determinism, oracle, faults."""

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from bookrl import banks
from bookrl.factory import make_env, make_task
from bookrl.scenario import sample_scenarios, take
from bookrl.task.success import FAILURE_MODES
from tests.conftest import make_cfg, run_to_end


def rows_for(cfg, n, seed=7, clearance_mm=3.0, scale=1.0):
    return sample_scenarios(cfg.env, seed, n, clearance_mm / 1000, scale, "broad", 7)


@pytest.mark.parametrize("n", [1, 4])
def test_env_meets_torchrl_specs_and_rolls_out_observations_within_unit_range(n):
    cfg = make_cfg("+experiment=residual", f"env.num_envs={n}", "env.num_workers=0")
    env = make_env(cfg)
    try:
        check_env_specs(env)
        td = env.rollout(5, break_when_any_done=False)
        assert td.batch_size == torch.Size([n, 5])
        assert td["next", "observation"].shape == (n, 5, 12)
        assert torch.all(td["next", "observation"].abs() <= 1.0)
    finally:
        env.close()


def test_zero_residual_equals_nominal():
    cfg = make_cfg("env.num_envs=3", "env.num_workers=0")
    rows = rows_for(cfg, 3)
    out = {}
    for mode in ("nominal", "residual"):
        task = make_task(cfg, mode=mode)
        try:
            task.reset(None, rows)
            states = []
            for _ in range(120):
                task.step(np.zeros((3, 6)))
                states.append(task.state.copy())
            out[mode] = np.stack(states)
        finally:
            task.close()
    np.testing.assert_array_equal(out["nominal"], out["residual"])


def test_same_bank_row_gives_same_outcome_in_any_scene_worker_and_after_other_episodes():
    """The same bank row gives the same outcome in scene 0 of one pool and scene 3 of another, after other episodes."""
    cfg = make_cfg("env.num_envs=4", "env.num_workers=2")
    rows = rows_for(cfg, 5)
    target = take(rows, [0])
    a = make_task(cfg.copy(), num_envs=1, mode="nominal")
    try:
        ref_modes, ref_steps, ref_err = run_to_end(a, target, max_steps=250)
    finally:
        a.close()
    # the reference episode ended (else both runs would report "no outcome" and compare equal)
    assert ref_modes[0] >= 0 and 0 < ref_steps[0] <= 250 and ref_err, (ref_modes, ref_steps)
    b = make_task(cfg, mode="nominal")
    try:
        run_to_end(b, take(rows, [1, 2, 3, 4]), max_steps=60)  # some history first
        order = take(rows, [1, 2, 3, 0])  # target row now in scene 3 (worker 2)
        modes, steps, err = run_to_end(b, order, max_steps=250)
    finally:
        b.close()
    assert modes[3] == ref_modes[0] and steps[3] == ref_steps[0]
    for k in ref_err:
        np.testing.assert_array_equal(err[k][3], ref_err[k][0])


def test_a_pool_whose_drive_has_a_wrench_limit_refuses_a_step_without_the_servo_caps():
    """Without caps the workers would read zeros: an arm with no force, which falls with the book (a hold test once
    measured that as the grasp). The soft model's drive has no limit and steps without them."""
    from bookrl.control.release import GRIP_HOLD
    from bookrl.errors import BookRLError

    for physics, capped in (((), True), (("env=soft",), False)):
        task = make_task(make_cfg("+experiment=residual", *physics, "env.num_workers=0"), num_envs=1)
        try:
            task.reset()
            q, grip = task.state[:, task.L.q], np.full(1, GRIP_HOLD)
            if capped:
                with pytest.raises(BookRLError, match="wrench_limit"):
                    task.pool.step(q, grip, task.n_sub)
            else:
                task.pool.step(q, grip, task.n_sub)
        finally:
            task.close()


@pytest.mark.slow
def test_a_scene_pool_shared_by_several_tasks_gives_the_outcomes_of_a_fresh_one_and_is_built_once():
    """ScenePools (the protocols' runs): the second task runs on the first task's scenes, after its episodes,
    with the outcome a new pool gives; the tasks' close() leaves the pool open, the block's end closes it."""
    from bookrl.sim.pool_cache import ScenePools

    cfg = make_cfg("env.num_envs=4", "env.num_workers=2")
    rows = rows_for(cfg, 5)
    fresh = make_task(cfg.copy(), mode="nominal")
    try:
        ref_modes, ref_steps, ref_err = run_to_end(fresh, take(rows, [1, 2, 3, 0]), max_steps=250)
    finally:
        fresh.close()
    assert ref_modes[3] >= 0 and 0 < ref_steps[3] <= 250, (ref_modes, ref_steps)  # the target episode ended
    with ScenePools() as pools:
        first = make_task(cfg.copy(), mode="residual", pools=pools)
        try:
            run_to_end(first, take(rows, [0, 4, 2, 1]), policy=lambda t: np.full((4, 6), 0.5), max_steps=60)
        finally:
            first.close()
        second = make_task(cfg.copy(), mode="nominal", pools=pools)
        try:
            assert second.pool is first.pool and pools.built == 1
            modes, steps, err = run_to_end(second, take(rows, [1, 2, 3, 0]), max_steps=250)
        finally:
            second.close()
        procs = list(first.pool.procs)
        assert procs and all(p.is_alive() for p in procs)  # the tasks' close() left it open
    assert not any(p.is_alive() for p in procs)  # the block's end closed it
    np.testing.assert_array_equal(modes, ref_modes)
    np.testing.assert_array_equal(steps, ref_steps)
    for k in ref_err:
        np.testing.assert_array_equal(err[k], ref_err[k])


@pytest.mark.slow
def test_scenes_past_the_last_row_are_not_stepped_and_the_rows_outcomes_do_not_change():
    """Three rows on four scenes (two workers): scene 3 has no row from the start and the scene that ends first
    has none after; idle scenes keep their physics state while the others run, and every row's outcome is
    the one it has on a pool of its own."""
    from bookrl.episodes import run_episodes

    cfg = make_cfg("env.num_envs=4", "env.num_workers=2")
    rows = rows_for(cfg, 3)
    env = make_env(cfg)
    idle_states = []

    def watch(td, env):
        c = td["condition"].reshape(-1).numpy()
        idle_states.append({i: env.task.state[i].copy() for i in np.flatnonzero(c < 0)})

    try:
        got = run_episodes(env, lambda td: td.set("action", torch.zeros(4, 6)), rows, on_step=watch)
    finally:
        env.close()
    frozen = 0
    for before, after in zip(idle_states, idle_states[1:]):
        for i in before.keys() & after.keys():
            np.testing.assert_array_equal(before[i], after[i])
            frozen += 1
    assert frozen > 100  # scene 3 idle through every step, others after their episode
    for k in range(3):
        alone = make_env(make_cfg("env.num_envs=1", "env.num_workers=0"))
        try:
            want = run_episodes(alone, lambda td: td.set("action", torch.zeros(1, 6)), take(rows, [k]))[0]
        finally:
            alone.close()
        assert (got[k]["failure_mode"], got[k]["steps"]) == (want["failure_mode"], want["steps"]), k


def test_nominal_inserts_easy_books_and_random_ppo_only_inserts_none():
    cfg = make_cfg("env.num_envs=4", "env.num_workers=0")
    easy = sample_scenarios(cfg.env, 11, 4, 0.005, 0.0, "broad", 7)  # centred, unperturbed, 5 mm
    task = make_task(cfg, mode="nominal")
    try:
        modes, _, err = run_to_end(task, easy)
    finally:
        task.close()
    assert all(FAILURE_MODES[m] == "success" for m in modes), [FAILURE_MODES[m] for m in modes]
    assert np.all(err["lead_depth_mm"] >= 144.8)
    task = make_task(cfg, mode="ppo_only")
    rng = np.random.default_rng(0)
    try:
        modes, _, _ = run_to_end(task, easy, policy=lambda t: rng.uniform(-1, 1, (t.n, 6)))
    finally:
        task.close()
    assert not any(FAILURE_MODES[m] == "success" for m in modes)


def test_physics_fault_is_classified_and_env_keeps_running():
    cfg = make_cfg("env.num_envs=2", "env.num_workers=0")
    task = make_task(cfg, mode="nominal")
    try:
        task.reset(None, rows_for(cfg, 2))
        scene = task.pool.local.scenes[1]
        scene.c.resetBaseVelocity(scene.book, [50.0, 0, 0], [0, 0, 0])  # a penetration explosion
        _, reward, _, term, _, info = task.step(np.zeros((2, 6)))
        assert FAILURE_MODES[info["failure_mode"][1]] == "physics_fault" and term[1] and not term[0]
        assert np.all(np.isfinite(reward))
        task.reset(np.array([False, True]))
        obs, _, _, term, _, _ = task.step(np.zeros((2, 6)))
        assert np.all(np.isfinite(obs)) and not term.any()
    finally:
        task.close()


def test_reward_is_the_sum_of_its_named_terms_and_progress_grows_while_inserting():
    cfg = make_cfg("env.num_envs=1", "env.num_workers=0", "env.reward.slip_per_mm=1.0")
    task = make_task(cfg, mode="nominal")
    try:
        task.reset(None, rows_for(cfg, 1, scale=0.0, clearance_mm=5.0))
        total = {}
        for _ in range(40):
            _, reward, terms, _, _, _ = task.step(np.zeros((1, 6)))
            assert np.isclose(reward[0], sum(v[0] for v in terms.values()))
            for k, v in terms.items():
                total[k] = total.get(k, 0.0) + v[0]
        assert set(total) == {"progress", "lateral", "vertical", "yaw", "success", "drop", "action_l2", "slip", "overlap"}
        assert total["progress"] > 10.0  # tens of mm inserted at 1 per mm
        assert total["slip"] <= 0.0 and total["overlap"] <= 0.0  # penalties only (bookrl/task/reward.py; tests/test_reward.py)
    finally:
        task.close()


def test_regenerated_banks_match_their_manifest_hash_and_a_prefix_is_a_smaller_draw():
    cfg = make_cfg()
    manifest = banks.read_manifest()
    for name in ("easy_5mm", "deploy_3p84mm"):
        rows = banks.generate(name, cfg.env, 7)
        assert banks.content_hash(rows) == manifest[name]["sha256"]
        assert len(rows["index"]) == banks.RECIPES[name]["n"]
    # prefix property: the first K rows of a bank are a K-row draw
    rows = banks.generate("deploy_3p84mm", cfg.env, 7)
    recipe = dict(banks.RECIPES["deploy_3p84mm"], n=10)
    np.testing.assert_array_equal(banks.generate("x", cfg.env, 7, recipe)["p_lateral"], rows["p_lateral"][:10])


def test_clearance_sets_slot_width_exactly():
    from bookrl.shelf import shelf_layout

    cfg = make_cfg()
    for c in (1.0, 3.0, 3.84):
        row = take(rows_for(cfg, 3, clearance_mm=c), 2)
        assert abs(shelf_layout(row, cfg.env.shelf).slot_width_m - (0.034 + c / 1000)) < 1e-12


def test_step_outputs_do_not_change_when_the_scene_is_reset():
    cfg = make_cfg("env.num_envs=2", "env.num_workers=0")
    env = make_env(cfg)
    try:
        td = env.reset()
        td.set("action", torch.zeros(2, 6))
        for _ in range(3):
            td = env.step(td)
        steps = td["next", "episode_steps"].clone()
        slot = td["next", "slot_index"].clone()
        td["next"].set("_reset", torch.ones(2, 1, dtype=torch.bool))
        env.reset(td["next"].clone())
        assert torch.equal(td["next", "episode_steps"], steps) and int(steps[0]) == 3
        assert torch.equal(td["next", "slot_index"], slot)
    finally:
        env.close()
