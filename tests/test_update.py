"""The PPO update's arithmetic: train.precision and the whole-batch minibatch."""

from types import SimpleNamespace

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP

from bookrl.config import CONF_DIR
from bookrl.control.fusion import ACTION_DIM
from bookrl.policy import OBS_KEY, MixedPrecisionMLP, make_actor, make_critic
from bookrl.ppo import make_ppo, ppo_update, update_dtype
from bookrl.task.observation import OBS_DIM

SPEC = Bounded(low=-1.0, high=1.0, shape=(ACTION_DIM,), dtype=torch.float32)


def _train_cfg(**overrides):
    t = OmegaConf.load(CONF_DIR / "train" / "ppo.yaml")
    t.precision = "fp32"
    for k, v in overrides.items():
        t[k] = v
    return t


def test_mixed_precision_mlp_is_torchrls_mlp_without_autocast():
    torch.manual_seed(0)
    ours = MixedPrecisionMLP(in_features=OBS_DIM, out_features=ACTION_DIM, num_cells=[64, 64], activation_class=nn.ReLU)
    theirs = MLP(in_features=OBS_DIM, out_features=ACTION_DIM, num_cells=[64, 64], activation_class=nn.ReLU)
    theirs.load_state_dict(ours.state_dict())  # the same keys: checkpoints load either way
    x = torch.randn(32, OBS_DIM)
    assert torch.equal(ours(x), theirs(x))


def test_under_bf16_autocast_outputs_stay_float32_and_log_probs_within_1e_3():
    torch.manual_seed(0)
    actor = make_actor(SPEC, last_layer_gain=1.0)
    td = TensorDict({OBS_KEY: torch.randn(4096, OBS_DIM)}, [4096])
    with torch.no_grad():
        td = actor(td)
        want = actor.get_dist(td.clone()).log_prob(td["action"])
        with torch.autocast("cpu", dtype=torch.bfloat16):
            dist = actor.get_dist(td.clone())
            got = dist.log_prob(td["action"])
    assert got.dtype == torch.float32
    # the bf16 hidden layers move the mean by ~0.1 % (measured), so PPO's first-epoch ratio stays ~1
    assert float((got - want).abs().max()) < 1e-2
    assert float((got - want).abs().mean()) < 1e-3


def test_update_precision_resolves_auto_to_bf16_only_on_cpus_with_amx_tiles():
    assert update_dtype("fp32") is torch.float32
    assert update_dtype("bf16") is torch.bfloat16
    amx = getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()
    assert update_dtype("auto") is (torch.bfloat16 if amx else torch.float32)


def _batch(envs=8, steps=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    actor = make_actor(SPEC, last_layer_gain=1.0)
    td = TensorDict({OBS_KEY: torch.randn(envs, steps, OBS_DIM, generator=g)}, [envs, steps])
    with torch.no_grad():
        td = actor(td)
    done = torch.zeros(envs, steps, 1, dtype=torch.bool)
    done[:, -1] = True
    td["next"] = TensorDict(
        {
            OBS_KEY: torch.randn(envs, steps, OBS_DIM, generator=g),
            "reward": torch.randn(envs, steps, 1, generator=g),
            "done": done,
            "terminated": done.clone(),
        },
        [envs, steps],
    )
    return td


def _run(t, frames):
    torch.manual_seed(1)
    actor, critic = make_actor(SPEC, last_layer_gain=1.0), make_critic()
    loss_module, gae, optim, params = make_ppo(t, actor, critic)
    sizes = SimpleNamespace(frames_per_batch=frames, minibatch=int(t.minibatch_size))
    return SimpleNamespace(
        cfg=SimpleNamespace(train=t), gae=gae, buffer=None, sizes=sizes, loss_module=loss_module, optim=optim, params=params
    )


def test_a_whole_batch_minibatch_gives_the_gradient_of_a_shuffled_copy_and_leaves_the_batch_alone():
    """One minibatch per epoch: the loss on the batch as it is has the gradient of the loss on the shuffled
    copy a sampler without replacement returns (the same sum in another order). The entropy bonus is off:
    TanhNormal's entropy is a one-sample Monte Carlo estimate, whose draws land on other rows when shuffled."""
    batch = _batch()
    frames = batch.numel()
    t = _train_cfg(minibatch_size=frames, epochs=1, entropy_coeff=0.0)
    run = _run(t, frames)
    before = batch.clone()
    ppo_update(run, batch)
    for key in before.keys(include_nested=True, leaves_only=True):
        assert torch.equal(batch[key], before[key]), key  # GAE adds keys; nothing it had is changed

    ref = _run(t, frames)
    with torch.no_grad():
        ref.gae(before)
    shuffled = before.reshape(-1)[torch.randperm(frames, generator=torch.Generator().manual_seed(2))]
    out = ref.loss_module(shuffled)
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    torch.nn.utils.clip_grad_norm_(ref.params, float(t.max_grad_norm))
    for a, b in zip(run.params, ref.params):  # ppo_update leaves its last (clipped) gradient in .grad
        assert torch.allclose(a.grad, b.grad, rtol=1e-4, atol=1e-7), float((a.grad - b.grad).abs().max())


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_an_update_in_either_precision_moves_the_weights_the_same_way(precision):
    """bf16 products change the update's rounding, not its direction: after 3 epochs the weight change
    agrees with fp32's (cosine > 0.99)."""
    batch = _batch()
    frames = batch.numel()
    runs = {}
    for prec in ("fp32", precision):
        run = _run(_train_cfg(minibatch_size=frames, epochs=3, precision=prec), frames)
        start = [p.detach().clone() for p in run.params]
        ppo_update(run, batch.clone())
        runs[prec] = torch.cat([(p.detach() - s).flatten() for p, s in zip(run.params, start)])
    cos = torch.nn.functional.cosine_similarity(runs["fp32"], runs[precision], dim=0)
    assert float(cos) > 0.99


def test_a_rows_deterministic_action_does_not_depend_on_the_batch_around_it():
    """Evaluation: the same observation gives bit-identical actions alone, among 7 others or in a batch of 100
    (across a block boundary of POLICY_BLOCK_ROWS), so a bank row's outcome does not depend on env.num_envs."""
    from bookrl.policy import POLICY_BLOCK_ROWS, deterministic

    torch.manual_seed(0)
    act = deterministic(make_actor(SPEC, last_layer_gain=1.0))
    obs = torch.randn(100, OBS_DIM)
    batched = act(TensorDict({OBS_KEY: obs}, batch_size=[100])).get("action")
    for i in (0, 5, POLICY_BLOCK_ROWS - 1, POLICY_BLOCK_ROWS, 99):
        alone = act(TensorDict({OBS_KEY: obs[i : i + 1]}, batch_size=[1])).get("action")[0]
        lo = min(max(0, i - 3), 100 - 8)
        among = act(TensorDict({OBS_KEY: obs[lo : lo + 8]}, batch_size=[8])).get("action")[i - lo]
        assert torch.equal(alone, batched[i]) and torch.equal(among, batched[i])
    assert batched.abs().max() > 0.1  # a non-trivial policy


def test_the_deterministic_action_is_torchrls_deterministic_sample_bit_for_bit():
    """policy.deterministic computes the squashed mean from the mean head alone; TorchRL's actor under
    ExplorationType.DETERMINISTIC gives the same bits, saturated rows (the TANH_LIM clamp) included."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from bookrl.policy import POLICY_BLOCK_ROWS, TANH_LIM, deterministic

    torch.manual_seed(1)
    actor = make_actor(SPEC, last_layer_gain=1.0)
    obs = torch.randn(POLICY_BLOCK_ROWS, OBS_DIM) * torch.tensor([1.0] * (OBS_DIM - 1) + [300.0])  # some saturate
    ours = deterministic(actor)(TensorDict({OBS_KEY: obs}, batch_size=[POLICY_BLOCK_ROWS])).get("action")
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        theirs = actor(TensorDict({OBS_KEY: obs}, batch_size=[POLICY_BLOCK_ROWS])).get("action")
    assert torch.equal(ours, theirs)
    assert (theirs.abs() == torch.tensor(TANH_LIM)).any()  # the clamp is exercised
