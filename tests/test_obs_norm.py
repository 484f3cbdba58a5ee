"""The observation normaliser's statistics: their dtype, what float32 running means lose, and what a checkpoint's
statistics keep."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from bookrl.errors import BookRLError
from bookrl.policy import OBS_KEY, check_stats_dtype, make_actor, obs_normaliser

N_ROWS = 256  # rows per update: one step of a training's 256 scenes


def spine_like_batches(n_batches: int, seed: int = 0):
    """12-column observations whose column 10 behaves as spine_x: cos of a yaw of std 0.005 rad, except in the
    rare row (1 in 10,000) of a book that fell over (yaw up to 1.6 rad); the other columns are plain unit noise."""
    gen = torch.Generator().manual_seed(seed)
    for _ in range(n_batches):
        x = torch.randn(N_ROWS, 12, generator=gen)
        fell = torch.rand(N_ROWS, generator=gen) < 1e-4
        yaw = torch.where(fell, 1.6 * torch.rand(N_ROWS, generator=gen), 0.005 * torch.randn(N_ROWS, generator=gen))
        x[:, 10] = torch.cos(yaw)
        yield x


def fed(norm, batches):
    rows = []
    for x in batches:
        td = TensorDict({OBS_KEY: x}, batch_size=[x.shape[0]])
        norm._step(td, td.clone())
        rows.append(x.double())
    return torch.cat(rows)


def implied_std(norm) -> torch.Tensor:
    loc, second = norm[0]._loc[OBS_KEY].double(), norm[0]._var[OBS_KEY].double()
    return (torch.maximum(second, loc.pow(2)) - loc.pow(2)).sqrt()


def test_float64_statistics_resolve_a_near_constant_features_spread_that_float32_running_means_lose():
    f32, f64 = obs_normaliser(10.0, torch.float32), obs_normaliser(10.0, torch.float64)
    rows = fed(f32, spine_like_batches(2000))  # 512,000 rows, as 2,000 steps of 256 scenes
    fed(f64, spine_like_batches(2000))
    exact = rows.std(0, unbiased=False)
    assert f64[0]._loc[OBS_KEY].dtype == torch.float64
    torch.testing.assert_close(implied_std(f64), exact, rtol=1e-6, atol=0)
    # float32: a step's increment below half an ulp of a mean near 1 is rounded away (measured: 45 % too high)
    assert abs(implied_std(f32)[10] / exact[10] - 1) > 0.2
    torch.testing.assert_close(implied_std(f32)[:10], exact[:10], rtol=1e-3, atol=0)  # the unit-noise columns


def test_the_normalised_observation_keeps_the_observations_dtype_and_float32_statistics_their_old_arithmetic():
    norm = obs_normaliser(10.0, torch.float32)
    fed(norm, spine_like_batches(20))
    norm[0].freeze()
    x = next(spine_like_batches(1, seed=1))
    out = norm._step(TensorDict({OBS_KEY: x}, [N_ROWS]), TensorDict({OBS_KEY: x}, [N_ROWS]))[OBS_KEY]
    loc, second = norm[0]._loc[OBS_KEY], norm[0]._var[OBS_KEY]
    by_hand = ((x - loc) / (torch.maximum(second, loc.pow(2)) - loc.pow(2)).sqrt().clamp_min(1e-4)).clamp(-10, 10)
    assert torch.equal(out, by_hand)
    wide = obs_normaliser(10.0, torch.float64)
    fed(wide, spine_like_batches(20))
    out64 = wide._step(TensorDict({OBS_KEY: x}, [N_ROWS]), TensorDict({OBS_KEY: x}, [N_ROWS]))[OBS_KEY]
    assert out64.dtype == torch.float32


def test_loaded_statistics_keep_their_dtype_and_a_resume_must_name_it():
    old = obs_normaliser(10.0, torch.float32)
    fed(old, spine_like_batches(5))
    new = obs_normaliser(10.0, torch.float64)
    new.load_state_dict(old.state_dict())
    assert new[0].dtype_in_use == torch.float32
    check_stats_dtype(new[0], "float32", "last.pt")
    with pytest.raises(
        BookRLError,
        match=r"train.obs_stats_dtype=float64 not allowed for this resume: checkpoint "
        r"'last.pt' holds float32 observation statistics; resume with train.obs_stats_dtype=float32",
    ):
        check_stats_dtype(new[0], "float64", "last.pt")
    before = old[0]._loc[OBS_KEY].clone()
    new[0].cast_stats(torch.float64)  # init_from: a new run goes on in its own dtype
    assert new[0].dtype_in_use == torch.float64 and torch.equal(new[0]._loc[OBS_KEY], before.double())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_exported_policy_normalises_as_the_checkpoints_statistics_do(dtype):
    from torchrl.data import Bounded

    from bookrl.exporting.frozen import FrozenFloat64Policy, frozen_policy, reference_actions

    torch.manual_seed(0)
    norm = obs_normaliser(10.0, dtype)
    fed(norm, spine_like_batches(50))
    actor = make_actor(Bounded(-1.0, 1.0, shape=(1, 6), dtype=torch.float32), last_layer_gain=1.0)
    meta = {"mode": "residual", "obs_dim": 12, "act_dim": 6, "hidden": [256, 256], "obs_clip": 10.0, "robot": "panda"}
    data = {"actor": actor.state_dict(), "obs_norm": norm.state_dict(), "meta": meta, "frames": 1}
    policy = frozen_policy(data)
    assert isinstance(policy, FrozenFloat64Policy) == (dtype == torch.float64)
    x = torch.cat([next(spine_like_batches(1, seed=2)) for _ in range(2)])
    torch.testing.assert_close(policy(x), reference_actions(data, x), rtol=0, atol=1e-6)


@pytest.mark.slow
def test_a_default_run_checkpoints_float64_statistics_and_resumes_only_in_them(tmp_path):
    from bookrl import checkpoint as ckpt
    from bookrl.training import train
    from tests.conftest import make_cfg

    tiny = ["+experiment=residual", "train=tiny", "env.num_workers=0", "logger=csv"]
    path = train(make_cfg(*tiny), tmp_path / "a")  # the default: float64
    stats = ckpt.load(path)["obs_norm"]["transforms.0._extra_state"]
    assert stats["loc.-|-.observation"].dtype == stats["var.-|-.observation"].dtype == torch.float64
    with pytest.raises(BookRLError, match=r"train.obs_stats_dtype=float32"):  # the run's record says float64
        train(make_cfg(*tiny, "train.total_frames=2048", "train.obs_stats_dtype=float32", f"resume={path}"), tmp_path / "b")
    resumed = train(make_cfg(*tiny, "train.total_frames=2048", "train.obs_stats_dtype=float64", f"resume={path}"), tmp_path / "c")
    assert ckpt.load(resumed)["obs_norm"]["transforms.0._extra_state"]["loc.-|-.observation"].dtype == torch.float64
    # init_from: a float32 run started from the float64 one goes on in float32
    started = train(
        make_cfg(*tiny, f"init_from={path}", "train.total_frames=256", "train.obs_stats_dtype=float32"), tmp_path / "d"
    )
    assert ckpt.load(started)["obs_norm"]["transforms.0._extra_state"]["loc.-|-.observation"].dtype == torch.float32
