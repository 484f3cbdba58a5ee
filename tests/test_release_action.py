"""eval.release_action=sampled: the policy's release column drawn as in training, its motion deterministic,
and a bank row's outcome still a function of the row alone."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from bookrl import banks
from bookrl.control.fusion import ACTION_DIM, RELEASE_COLUMN
from bookrl.episodes import ReleaseNoise, evaluate_rows
from bookrl.policy import OBS_KEY, TANH_LIM, deterministic, make_actor, mean_network, release_std
from bookrl.scenario import take
from bookrl.task.observation import OBS_DIM
from tests.conftest import make_cfg

SPEC = Bounded(low=-1.0, high=1.0, shape=(ACTION_DIM,), dtype=torch.float32)


def test_a_sampled_release_moves_only_the_release_column_by_the_learned_std():
    torch.manual_seed(0)
    actor = make_actor(SPEC, init_std_release=0.07, last_layer_gain=1.0)
    obs = torch.randn(10, OBS_DIM)
    td = lambda: TensorDict({OBS_KEY: obs}, batch_size=[10])  # noqa: E731
    eps = torch.linspace(-2.0, 2.0, 10)
    plain = deterministic(actor)(td()).get("action")
    zero = deterministic(actor, lambda _: torch.zeros(10))(td()).get("action")
    sampled = deterministic(actor, lambda _: eps)(td()).get("action")
    assert abs(release_std(actor) - 0.07) < 1e-6
    assert torch.equal(zero, plain)  # no noise: the deterministic action, bit for bit
    assert torch.equal(sampled[:, :RELEASE_COLUMN], plain[:, :RELEASE_COLUMN])  # motion untouched
    with torch.no_grad():
        loc = mean_network(actor)(obs)[:, RELEASE_COLUMN]
    want = torch.tanh(loc + release_std(actor) * eps).clamp(-TANH_LIM, TANH_LIM)
    torch.testing.assert_close(sampled[:, RELEASE_COLUMN], want, rtol=0, atol=1e-6)
    assert not torch.equal(sampled[:, RELEASE_COLUMN], plain[:, RELEASE_COLUMN])


def _noise_of(seed, row_key, steps):
    env = SimpleNamespace(row_key=np.asarray(row_key, np.int64), task=SimpleNamespace(max_steps=600))
    td = TensorDict({"episode_steps": torch.as_tensor(steps).reshape(-1, 1)}, batch_size=[len(steps)])
    return ReleaseNoise(seed, env)(td)


def test_the_release_noise_is_a_function_of_seed_row_and_step_alone():
    a = _noise_of(0, [[3001, 5], [3001, 6], [-1, -1]], [10, 10, 10])
    b = _noise_of(0, [[3001, 6], [3001, 5]], [10, 10])  # the same rows in other scenes
    assert a[0] == b[1] and a[1] == b[0] and a[0] != a[1]
    assert a[2] == 0.0  # a scene without a row: the deterministic action
    assert _noise_of(0, [[3001, 5]], [11])[0] != a[0]  # another step
    assert _noise_of(1, [[3001, 5]], [10])[0] != a[0]  # another evaluation seed
    assert _noise_of(0, [[3003, 5]], [10])[0] != a[0]  # the same index of another bank
    many = _noise_of(0, [[3001, k] for k in range(400)], [0] * 400)
    assert abs(many.mean()) < 0.2 and abs(many.std() - 1.0) < 0.15  # standard normal


@pytest.mark.slow
def test_a_bank_row_keeps_its_outcome_under_sampled_release_alone_or_among_others():
    """The shipped seed-0 policy with its release sampled: row 3 of controller_3mm alone (one scene) and in scene
    1 of four give the same episode, and the release fires."""
    cfg = make_cfg(
        "+experiment=residual",
        "checkpoint=policies/residual_ppo10M_s0.pt",
        "eval.release_action=sampled",
        "env.num_workers=0",
    )
    rows, _ = banks.load("controller_3mm", cfg.env, 7)
    alone, _ = evaluate_rows(cfg, "residual", cfg.checkpoint, take(rows, [3]))
    among, _ = evaluate_rows(cfg, "residual", cfg.checkpoint, take(rows, [27, 3, 28, 31]))
    keys = ("failure_mode", "steps", "lead_depth_mm", "release_depth_mm", "peak_force_n")
    assert [alone[0][k] for k in keys] == [among[1][k] for k in keys]
    assert np.isfinite(alone[0]["release_depth_mm"])


def test_the_traced_release_chance_is_near_one_just_under_the_threshold_and_nil_well_under_it():
    from bookrl.analysis.release import release_chance

    steps = 60
    ones, zeros = np.ones(steps), np.zeros(steps)
    assert release_chance(np.full(steps, 0.46), zeros, "residual", 0.107, steps) > 0.999  # just under 0.5
    assert release_chance(np.full(steps, -0.25), zeros, "ppo_only", 0.111, steps) < 1e-6  # well under it
    assert release_chance(np.full(steps, -0.9), ones, "residual", 0.1, steps) < 1e-6  # a firm veto of the request
    assert release_chance(zeros, ones, "residual", 0.1, steps) == 1.0  # the nominal's request, no veto
