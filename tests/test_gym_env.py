"""The gymnasium interface (bookrl/gym_env.py): `import bookrl` registers bookrl/BookInsertion-v0; gymnasium.make gives
one scene that passes gymnasium's env checker; gymnasium.make_vec gives a VectorEnv over ONE batched task of N scenes;
the Hydra options reach the task; a bad one is bookrl's one-line error."""

import subprocess
import sys

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import bookrl  # noqa: E402  (registers the id)
from bookrl.errors import BookRLError  # noqa: E402
from bookrl.gym_env import BookInsertionGymEnv, BookInsertionVectorEnv, gym_config  # noqa: E402
from bookrl.insertion import InsertionTask  # noqa: E402

ID = bookrl.GYM_ID


@pytest.fixture
def make():
    made = []

    def _make(**kwargs):
        env = gymnasium.make(ID, **kwargs)
        made.append(env)
        return env

    yield _make
    for env in made:
        env.close()


def test_import_registers_without_loading_the_simulator():
    code = (
        "import sys, bookrl, gymnasium; assert bookrl.GYM_ID in gymnasium.registry; "
        "assert not {'torch', 'pybullet', 'bookrl.gym_env'} & set(sys.modules), sorted(sys.modules)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    no_gym = "import sys; sys.modules['gymnasium'] = None; import bookrl; print(bookrl.__version__)"
    subprocess.run([sys.executable, "-c", no_gym], check=True)


def test_single_env_passes_the_env_checker(make):
    from gymnasium.utils.env_checker import check_env

    env = make()
    assert isinstance(env.unwrapped, BookInsertionGymEnv)
    assert env.observation_space == gymnasium.spaces.Box(-np.inf, np.inf, (12,), np.float32)
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, (6,), np.float32)
    assert env.unwrapped.task.n == 1 and env.unwrapped.task.pool.num_workers == 0
    check_env(env.unwrapped, skip_render_check=True)


def test_same_seed_same_first_observation(make):
    a, b = make(seed=5), make(seed=9)
    first, _ = a.reset(seed=11)
    again, _ = b.reset(seed=11)
    np.testing.assert_array_equal(first, again)
    other, _ = b.reset(seed=12)
    assert not np.array_equal(first, other)
    a.step(np.zeros(6, np.float32))
    np.testing.assert_array_equal(a.reset(seed=11)[0], first)  # reseeding rewinds the stream


def test_episode_end_carries_the_outcome(make):
    env = make(overrides=["env.episode_s=0.05"])  # 3 control steps at 60 Hz: truncated
    env.reset(seed=0)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
    assert terminated or truncated
    assert {"success", "success_paper", "failure_mode", "episode_steps", "metrics"} <= set(info)
    assert info["episode_steps"] == 3 and isinstance(info["failure_mode"], str)


def test_vector_env_is_one_batched_task():
    vec = gymnasium.make_vec(ID, num_envs=4, num_workers=1, overrides=["env.episode_s=0.05"])
    try:
        assert isinstance(vec, BookInsertionVectorEnv) and vec.num_envs == 4
        tasks = [v for v in vars(vec).values() if isinstance(v, InsertionTask)]
        assert len(tasks) == 1 and tasks[0].n == 4
        task = tasks[0]
        assert vec.observation_space.shape == (4, 12) and vec.single_action_space.shape == (6,)
        assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
        obs, _ = vec.reset(seed=[3, 4, 5, 6])  # one stream: the first seed
        np.testing.assert_array_equal(obs, task.observe().astype(np.float32))
        for step in range(3):
            obs, rewards, terminations, truncations, infos = vec.step(np.zeros((4, 6), np.float32))
            assert obs.dtype == np.float32 and obs.shape == (4, 12) and rewards.shape == (4,)
            np.testing.assert_array_equal(obs, task.observe().astype(np.float32))
        ended = terminations | truncations
        assert ended.all()  # every episode ends at step 3: reset in the same step, the last observation kept
        assert infos["_final_obs"].all() and infos["final_info"]["episode_steps"].tolist() == [3] * 4
        assert (task.steps == 0).all()
        single = BookInsertionGymEnv(overrides=["env.episode_s=0.05"])
        try:
            first, _ = single.reset(seed=3)
        finally:
            single.close()
        np.testing.assert_array_equal(vec.reset(seed=3)[0][0], first)  # scene 0 of the stream = the single env's
    finally:
        vec.close()
    assert vec.episodes.task is None


def test_bank_rows_in_order(make):
    env = make(bank="easy_5mm")
    episodes = env.unwrapped.episodes
    first, _ = env.reset(seed=0)
    env.reset()
    assert episodes.cursor == 2 and len(episodes.bank_rows["index"]) == 16
    np.testing.assert_array_equal(env.reset(seed=0)[0], first)  # a seeded reset rewinds the bank


def test_overrides_reach_the_task(make):
    env = make(overrides=["env.clearance_mm=5"])
    task = env.unwrapped.task
    assert float(task.cfg.clearance_mm) == 5.0 and task.stream.clearance_m == pytest.approx(0.005)
    cfg, _ = gym_config(2, ["+experiment=residual", "env.clearance_mm=4", "robot=xarm7"])
    assert cfg.robot.name == "xarm7" and cfg.env.clearance_mm == 4 and cfg.env.num_envs == 2
    assert cfg.controller.mode == "residual"
    cfg, _ = gym_config(1, experiment="nominal", robot="xarm7", clearance_mm=2, seed=7)
    assert (cfg.robot.name, cfg.env.clearance_mm, cfg.seed, cfg.controller.mode) == ("xarm7", 2.0, 7, "nominal")
    cfg, _ = gym_config(1, ["env.clearance_mm=1"], clearance_mm=2)
    assert cfg.env.clearance_mm == 1  # an explicit override wins over a convenience


@pytest.mark.parametrize(
    "overrides, says",
    [
        (["env.clearance_mm=50"], "clearance_mm"),
        (["env.no_such_key=1"], "env.no_such_key"),
        (["robot=ur5"], "unknown robot 'ur5'; allowed: panda, xarm7"),
        (["eval.bank=nope"], "nope"),
    ],
)
def test_bad_override_is_one_line_error(overrides, says):
    with pytest.raises(BookRLError) as err:
        gymnasium.make(ID, overrides=overrides)
    assert says in str(err.value) and "\n" not in str(err.value)
