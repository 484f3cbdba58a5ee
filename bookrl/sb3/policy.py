"""SB3's PPO with the paper's settings from train.*, its policy started as bookrl's actor starts.

    model = make_model(cfg.train, venv, seed)   # venv: VecNormalize over bookrl.sb3.vec_env.InsertionVecEnv

ResidualPolicy is SB3's ActorCriticPolicy (12-256-256-6 and 12-256-256-1, ReLU, SB3's orthogonal initialisation)
whose action head starts scaled by train.last_layer_gain with zero bias (0: the untrained residual is exactly zero,
the nominal controller) and whose state-independent log-std starts at log(train.init_std), log(train.init_std_release)
on the release column: bookrl.policy.make_actor's start. Its distribution is SB3's diagonal Gaussian, actions clipped
to [-1, 1] when applied (train.sb3.squash=false). SquashedResidualPolicy swaps in SB3's tanh-squashed Gaussian
(train.sb3.squash=true), the distribution of bookrl's TorchRL actor.
"""

from __future__ import annotations

import math

import torch
from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from bookrl.control.fusion import ACTION_DIM, RELEASE_COLUMN


class ResidualPolicy(ActorCriticPolicy):
    """SB3's ActorCriticPolicy, its mean head and log-std initialised as bookrl.policy.make_actor's."""

    def __init__(self, *args, init_std: float, init_std_release: float, last_layer_gain: float, **kwargs):
        super().__init__(*args, log_std_init=math.log(init_std), **kwargs)
        with torch.no_grad():  # after SB3's orthogonal initialisation (gain 0.01 for the action head)
            self.action_net.weight.mul_(last_layer_gain)
            self.action_net.bias.zero_()
            self.log_std[RELEASE_COLUMN] = math.log(init_std_release)


class SquashedResidualPolicy(ResidualPolicy):
    """ResidualPolicy with SB3's tanh-squashed diagonal Gaussian: actions tanh(u), u ~ N(mean, std), the
    deterministic action tanh(mean). ActorCriticPolicy builds a squashed Gaussian only for gSDE, so the
    distribution is set here before the networks are built. squash_output stays False: SB3 then clips the
    (already bounded) actions instead of rescaling them, which for the [-1, 1] box changes nothing."""

    def _build(self, lr_schedule) -> None:
        self.action_dist = SquashedDiagGaussianDistribution(ACTION_DIM)
        super()._build(lr_schedule)


def policy_class(squash: bool) -> type:
    return SquashedResidualPolicy if squash else ResidualPolicy


def make_model(t, venv, seed: int):
    """SB3's PPO on venv with every coefficient from t (cfg.train): the same keys TorchRL's PPO reads
    (bookrl.ppo.make_ppo). The value loss is SB3's MSE without clipping (train.loss_critic_type=l2)."""
    from stable_baselines3 import PPO

    hidden = [int(h) for h in t.hidden]
    frames_per_batch, num_envs = int(t.frames_per_batch), int(t.num_envs)
    return PPO(
        policy_class(bool(t.sb3.squash)),
        venv,
        learning_rate=float(t.lr),
        n_steps=frames_per_batch // num_envs,
        batch_size=min(int(t.minibatch_size), frames_per_batch),
        n_epochs=int(t.epochs),
        gamma=float(t.gamma),
        gae_lambda=float(t.gae_lambda),
        clip_range=float(t.clip_epsilon),
        clip_range_vf=None,
        normalize_advantage=bool(t.normalize_advantage),
        ent_coef=float(t.entropy_coeff),
        vf_coef=float(t.critic_coeff),
        max_grad_norm=float(t.max_grad_norm),
        policy_kwargs={
            "net_arch": {"pi": hidden, "vf": hidden},
            "activation_fn": nn.ReLU,
            "optimizer_kwargs": {"eps": float(t.adam_eps)},
            "init_std": float(t.init_std),
            "init_std_release": float(t.init_std_release),
            "last_layer_gain": float(t.last_layer_gain),
        },
        seed=int(seed),
        device="cpu",
        verbose=0,
    )
