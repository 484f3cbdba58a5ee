"""The policy as deployed: raw observation -> checkpoint's frozen normalisation -> actor mean head -> tanh
squash (or, for a checkpoint whose meta["action_squash"] is "clip", the clip to [-1, 1] of SB3's own Gaussian), as
one module that TorchScript compiles; and the library's own in-sim path on the same observations, which the exported
module must reproduce."""

from __future__ import annotations

import copy
import warnings

import torch
from torch import nn

from bookrl.checkpoint import action_squash, learner_of
from bookrl.control.fusion import ACTION_DIM
from bookrl.errors import BookRLError, first_line, require
from bookrl.policy import TANH_LIM, mean_network
from bookrl.task.observation import OBS_DIM


class FrozenPolicy(nn.Module):
    """Raw observation (B, 12) float32 -> deterministic action (B, 6) in [-1, 1]."""

    def __init__(self, mean_net: nn.Sequential, loc: torch.Tensor, scale: torch.Tensor, obs_clip: float, tanh_lim: float):
        super().__init__()
        self.net = mean_net
        self.register_buffer("loc", loc.detach().clone().to(torch.float32))
        self.register_buffer("scale", scale.detach().clone().to(torch.float32))
        self.obs_clip = float(obs_clip)
        self.tanh_lim = float(tanh_lim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = ((obs.to(torch.float32) - self.loc) / self.scale).clamp(-self.obs_clip, self.obs_clip)
        return torch.tanh(self.net(x)).clamp(-self.tanh_lim, self.tanh_lim)


class FrozenFloat64Policy(FrozenPolicy):
    """A policy whose normalisation is computed in float64 from float64 loc and scale: a train.learner=sb3
    checkpoint's (as SB3's VecNormalize and bookrl.policy.DoubleObservationNorm compute it), or a TorchRL one with
    float64 statistics (train.obs_stats_dtype=float64, as bookrl.policy.RunningObsNorm computes it); its action
    tanh(mean), or, for an sb3 checkpoint with train.sb3.squash=false (SB3's diagonal Gaussian), the mean clipped
    to [-1, 1]. A subclass, so that a float32 TorchRL policy's TorchScript stays what it was."""

    def __init__(self, mean_net, loc, scale, obs_clip: float, tanh_lim: float, clip_output: bool):
        super().__init__(mean_net, loc, scale, obs_clip, tanh_lim)
        self.loc = loc.detach().clone().to(torch.float64)  # the buffers, in float64
        self.scale = scale.detach().clone().to(torch.float64)
        self.clip_output = bool(clip_output)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = ((obs.to(torch.float64) - self.loc) / self.scale).to(torch.float32).clamp(-self.obs_clip, self.obs_clip)
        y = self.net(x)
        if self.clip_output:
            return y.clamp(-1.0, 1.0)
        return torch.tanh(y).clamp(-self.tanh_lim, self.tanh_lim)


def norm_loc_scale(vecnorm) -> tuple[torch.Tensor, torch.Tensor]:
    """(mean, std) (12,) of a restored RunningObsNorm, in its statistics' dtype, exactly as its `_norm` uses them
    (decay = 1); of an ObservationNorm (a train.learner=sb3 checkpoint's affine normalisation,
    bookrl.policy.affine_obs_normaliser), its loc and scale as it stores them."""
    from torchrl.envs.transforms import ObservationNorm

    from bookrl.policy import OBS_KEY

    if isinstance(vecnorm, ObservationNorm):  # as it is stored (float64 for DoubleObservationNorm)
        return vecnorm.loc.detach().clone(), vecnorm.scale.detach().clone()
    require(float(vecnorm.decay) == 1.0, f"observation normaliser with decay {vecnorm.decay}; export supports decay = 1")
    loc = vecnorm._loc.get(OBS_KEY)
    second = vecnorm._var.get(OBS_KEY)  # VecNormV2 stores the running E[x^2] under "var"
    second = torch.maximum(second, loc.pow(2))  # RunningObsNorm's clamp
    scale = (second - loc.pow(2)).sqrt().clamp_min(vecnorm.eps)
    return loc.clone(), scale


def _restore(data, spec):
    """bookrl.checkpoint.restore_policy without TorchRL's multi-process sharing warning (single process here)."""
    from bookrl.checkpoint import restore_policy

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="VecNorm wasn't initialized")
        return restore_policy(data, spec)


def frozen_policy(data: dict, path="checkpoint") -> FrozenPolicy:
    """FrozenPolicy from a loaded checkpoint dict (bookrl.checkpoint.load)."""
    from torchrl.data import Bounded

    for key in ("actor", "obs_norm", "meta"):
        require(key in data, f"checkpoint '{path}' has no '{key}'; it was not written by bookrl.train")
    meta = data["meta"]
    require(
        meta.get("mode") in ("residual", "ppo_only"),
        f"checkpoint '{path}' has controller mode '{meta.get('mode')}'; export needs residual or ppo_only",
    )
    require(
        meta.get("obs_dim") == OBS_DIM and meta.get("act_dim") == ACTION_DIM,
        f"checkpoint '{path}' has observation/action size {meta.get('obs_dim')}/{meta.get('act_dim')}; "
        f"export needs {OBS_DIM}/{ACTION_DIM}",
    )
    spec = Bounded(low=-1.0, high=1.0, shape=(1, ACTION_DIM), dtype=torch.float32)
    try:
        actor, norm = _restore(data, spec)
    except (RuntimeError, KeyError, TypeError, ValueError) as err:
        raise BookRLError(f"checkpoint '{path}': policy does not load ({first_line(err)[:160]})") from None
    vecnorm = norm[0]
    require(
        bool(vecnorm.initialized) and getattr(vecnorm, "_loc", True) is not None,
        f"checkpoint '{path}' has no observation statistics (normaliser never initialised)",
    )
    loc, scale = norm_loc_scale(vecnorm)
    require(
        loc.shape == (OBS_DIM,) and bool(torch.isfinite(loc).all() and torch.isfinite(scale).all()),
        f"checkpoint '{path}' has invalid observation statistics (shape {tuple(loc.shape)} or non-finite)",
    )
    mlp = mean_network(actor)
    layers = [copy.deepcopy(m) for m in mlp]
    require(
        all(isinstance(m, (nn.Linear, nn.ReLU)) for m in layers),
        f"checkpoint '{path}': actor has layers other than Linear/ReLU; export does not support it",
    )
    clip = float(norm[1].high)
    if learner_of(data) == "sb3" or loc.dtype == torch.float64:
        clip_output = action_squash(data) == "clip"
        return FrozenFloat64Policy(nn.Sequential(*layers).eval(), loc, scale, clip, TANH_LIM, clip_output).eval()
    return FrozenPolicy(nn.Sequential(*layers).eval(), loc, scale, clip, TANH_LIM).eval()


def reference_actions(data: dict, obs: torch.Tensor) -> torch.Tensor:
    """The in-sim path on raw observations: checkpoint normaliser (frozen) + actor, deterministic."""
    from tensordict import TensorDict
    from torchrl.data import Bounded
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from bookrl.policy import OBS_KEY, deterministic

    spec = Bounded(low=-1.0, high=1.0, shape=(obs.shape[0], 6), dtype=torch.float32)
    actor, norm = _restore(data, spec)
    td = TensorDict({OBS_KEY: obs.to(torch.float32).clone()}, batch_size=[obs.shape[0]])
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        td = norm._step(td, td)  # what TransformedEnv.step applies to "next"
        if action_squash(data) == "clip":  # TorchRL's actor is a TanhNormal: the clip is evaluation's own path
            return deterministic(actor, squash="clip")(td)["action"]
        return actor(td)["action"]
