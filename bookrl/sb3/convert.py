"""SB3's PPO state <-> bookrl's checkpoint format, so that evaluation, rollout, protocols and export read a
train.learner=sb3 checkpoint as they read any other, and training resumes from it.

    payload = training_payload(model, venv, actor, task, frames, meta, record, episodes)   # bookrl.checkpoint.save it
    frames = restore_training(data, model, venv, actor, task)                            # resume
    norm = frozen_normaliser(venv, clip)                                                  # evaluation's transform

What goes where (the keys of bookrl.checkpoint.training_payload):
- actor: bookrl.policy.make_actor's state dict, its mean MLP's Linear layers SB3's mlp_extractor.policy_net and
  action_net, its state-independent log-std SB3's log_std (make_actor's scale is exp of that parameter).
- critic: SB3's value branch as SB3 names it (mlp_extractor.value_net.*, value_net.*).
- optim: SB3's Adam (policy.optimizer) state.
- obs_norm: the affine map SB3's VecNormalize applies, loc = mean and scale = sqrt(var + epsilon), in float64 as
  SB3 computes it (bookrl.checkpoint.restore_policy builds TorchRL's ObservationNorm from them:
  bookrl.policy.affine_obs_normaliser), and VecNormalize's running statistics (running: mean, var, count; float64)
  for resuming.
- sb3: SB3's num_timesteps and update count.
The views below give SB3's pieces the state_dict / load_state_dict of the modules bookrl.checkpoint saves and
restores, so the checkpoint's layout, RNG and scenario-stream handling are bookrl.checkpoint's own.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from bookrl import checkpoint as ckpt
from bookrl.control.fusion import ACTION_DIM
from bookrl.errors import require

VALUE_PREFIXES = ("mlp_extractor.value_net.", "value_net.")  # SB3's value branch in ActorCriticPolicy.state_dict()


def sb3_mean_layers(policy) -> list[nn.Linear]:
    """The Linear layers of SB3's mean path, input to output: mlp_extractor.policy_net's, then action_net."""
    return [m for m in policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)] + [policy.action_net]


class ActorView:
    """SB3's mean network and log-std as a bookrl.policy.make_actor actor (one, built once: building draws from
    torch's random stream, which is forked here so the run's own stream does not move)."""

    def __init__(self, policy, hidden):
        from torchrl.data import Bounded

        from bookrl.policy import make_actor

        self.policy = policy
        spec = Bounded(low=-1.0, high=1.0, shape=(1, ACTION_DIM), dtype=torch.float32)
        with torch.random.fork_rng():
            self.actor = make_actor(spec, hidden=tuple(int(h) for h in hidden))

    def _pairs(self):
        from bookrl.policy import mean_network

        ours = [m for m in mean_network(self.actor) if isinstance(m, nn.Linear)]
        theirs = sb3_mean_layers(self.policy)
        require(len(ours) == len(theirs), f"SB3 policy has {len(theirs)} mean layers, bookrl's actor {len(ours)}")
        return list(zip(ours, theirs))

    def _log_std(self) -> nn.Parameter:
        return self.actor.module[0].module[1].state_independent_scale  # make_actor: Sequential(mean, scale)

    def synced(self):
        """The bookrl actor with SB3's current weights."""
        with torch.no_grad():
            for ours, theirs in self._pairs():
                ours.weight.copy_(theirs.weight)
                ours.bias.copy_(theirs.bias)
            self._log_std().copy_(self.policy.log_std)
        return self.actor

    def state_dict(self) -> dict:
        return {k: v.detach().clone() for k, v in self.synced().state_dict().items()}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state)
        with torch.no_grad():
            for ours, theirs in self._pairs():
                theirs.weight.copy_(ours.weight)
                theirs.bias.copy_(ours.bias)
            self.policy.log_std.copy_(self._log_std())


class ValueView:
    """SB3's value branch (mlp_extractor.value_net and value_net) as one module's state dict."""

    def __init__(self, policy):
        self.policy = policy

    def state_dict(self) -> dict:
        return {k: v.detach().clone() for k, v in self.policy.state_dict().items() if k.startswith(VALUE_PREFIXES)}

    def load_state_dict(self, state: dict) -> None:
        require(
            state and all(str(k).startswith(VALUE_PREFIXES) for k in state),
            "checkpoint's critic is not an SB3 value branch (mlp_extractor.value_net.*, value_net.*)",
        )
        missing, unexpected = self.policy.load_state_dict(state, strict=False)
        absent = [k for k in missing if k.startswith(VALUE_PREFIXES)]
        require(not unexpected and not absent, f"checkpoint's critic does not fit the SB3 policy ({(unexpected or absent)[:2]})")


class ObsNormView:
    """SB3 VecNormalize's observation statistics: the affine map it applies and its running mean, variance and
    count (float64, NumPy's RunningMeanStd, restored exactly)."""

    def __init__(self, venv):
        self.venv = venv

    def state_dict(self) -> dict:
        rms, eps = self.venv.obs_rms, float(self.venv.epsilon)
        return {
            "loc": torch.as_tensor(rms.mean, dtype=torch.float64).clone(),
            "scale": torch.as_tensor(np.sqrt(rms.var + eps), dtype=torch.float64).clone(),
            "epsilon": eps,
            "running": {
                "mean": torch.as_tensor(rms.mean, dtype=torch.float64).clone(),
                "var": torch.as_tensor(rms.var, dtype=torch.float64).clone(),
                "count": float(rms.count),
            },
        }

    def load_state_dict(self, state: dict) -> None:
        running = state.get("running") if isinstance(state, dict) else None
        require(isinstance(running, dict), "checkpoint's obs_norm has no SB3 VecNormalize statistics (running)")
        rms = self.venv.obs_rms
        rms.mean = running["mean"].numpy().astype(np.float64).copy()
        rms.var = running["var"].numpy().astype(np.float64).copy()
        rms.count = float(running["count"])


def frozen_normaliser(venv, clip: float):
    """The TorchRL transform that normalises as venv does now (bookrl.policy.affine_obs_normaliser)."""
    from bookrl.policy import affine_obs_normaliser

    state = ObsNormView(venv).state_dict()
    return affine_obs_normaliser(state["loc"], state["scale"], clip)


def training_payload(model, venv, actor: ActorView, task, frames: int, meta: dict, record: dict, episodes=()) -> dict:
    """bookrl.checkpoint.training_payload of an SB3 run, with SB3's step and update counts ("sb3")."""
    payload = ckpt.training_payload(
        actor, ValueView(model.policy), model.policy.optimizer, ObsNormView(venv), task.stream, frames, meta, record, episodes
    )
    payload["sb3"] = {"num_timesteps": int(frames), "n_updates": int(model._n_updates)}
    return payload


def restore_training(data: dict, model, venv, actor: ActorView, task) -> int:
    """An SB3 run put back where training_payload left it (bookrl.checkpoint.restore_training: the RNG streams and
    the scenario counter too); returns its frame count."""
    require("sb3" in data, "checkpoint has no 'sb3' (SB3's step count): it was not written by train.learner=sb3")
    frames = ckpt.restore_training(data, actor, ValueView(model.policy), model.policy.optimizer, ObsNormView(venv), task.stream)
    model.num_timesteps = frames
    model._n_updates = int(data["sb3"]["n_updates"])
    return frames


def restore_networks(data: dict, model, venv, actor: ActorView) -> None:
    """The policy, value branch and observation statistics of a checkpoint (init_from: a new run from them)."""
    ckpt.restore_networks(data, actor, ValueView(model.policy), ObsNormView(venv))
