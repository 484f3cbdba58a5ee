"""Actor and critic networks (SPEC: 12-256-256-6 and 12-256-256-1, ReLU) and the observation normaliser."""

from __future__ import annotations

import math

import torch
from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule
from torch import nn
from torchrl.envs.transforms import ClipTransform, Compose, ObservationNorm, VecNormV2
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator

from bookrl.control.fusion import ACTION_DIM, RELEASE_COLUMN
from bookrl.errors import BookRLError
from bookrl.task.observation import OBS_DIM

OBS_KEY = "observation"
HIDDEN = (256, 256)  # SPEC hidden layers of both networks


class RunningObsNorm(VecNormV2):
    """TorchRL's VecNormV2 with the variance clamped at zero before its square root, and its statistics kept in
    stats_dtype.

    The clamp: torchrl 0.14.1 computes var = E[x^2] - E[x]^2; for a near-constant feature with mean ~1 (the spine
    direction, cos(yaw) ~ 1) this cancels to a tiny negative number in float32 and the normalised observation
    becomes NaN (seen 13 steps into the first rollout).

    The dtype: the statistics are running means, moved towards each batch's mean by weight batch/count. In
    float32 an increment below half an ulp of the mean is rounded away, so late in a run a feature near 1 follows
    its data erratically: float32 trainings ended with spine_x's std anywhere from 0 (then floored at 1e-4) to
    0.023, and on a stream of its shape float32 statistics came out 45 % off where float64 ones are exact
    (tests/test_obs_norm.py). float64 is what SB3's VecNormalize keeps.
    The update and the normalisation compute in the statistics' dtype and the normalised observation is
    cast back to the observation's; statistics loaded from a checkpoint keep their own dtype, so a float32
    checkpoint normalises as it always did. Only the clamp and the dtype are ours; the statistics, their update
    and their state dict are the library's. Valid for decay = 1 (SB3-like).
    """

    def __init__(self, *args, stats_dtype: torch.dtype = torch.float32, **kwargs):
        super().__init__(*args, **kwargs)
        self.stats_dtype = stats_dtype

    @property
    def dtype_in_use(self) -> torch.dtype:
        """The statistics' dtype: stats_dtype until statistics exist, then theirs (a loaded checkpoint's)."""
        return self.stats_dtype if self._loc is None else self._loc.get(OBS_KEY).dtype

    @torch.no_grad()
    def cast_stats(self, dtype: torch.dtype) -> None:
        """The statistics in dtype from here on (a run started from another run's: train.init_from)."""
        self.stats_dtype = dtype
        if self._loc is not None:
            self._loc, self._var = self._loc.to(dtype), self._var.to(dtype)

    def _maybe_stateful_init(self, data):
        fresh = self._loc is None
        super()._maybe_stateful_init(data)
        if fresh and self._loc is not None:
            self._loc = self._loc.to(self.stats_dtype)
            self._var = self._var.to(self.stats_dtype)

    def _stateful_update(self, data):
        dtype = self.dtype_in_use
        return super()._stateful_update(data.apply(lambda x: x.to(dtype)))

    def _norm(self, data, loc, var, count):
        var = var.apply(lambda v, m: torch.maximum(v, m.pow(2)), loc)
        dtype = loc.get(OBS_KEY).dtype
        out = super()._norm(data.apply(lambda x: x.to(dtype)), loc, var, count)
        return out.apply(lambda y, x: y.to(x.dtype), data)


def stats_dtype(name: str) -> torch.dtype:
    """train.obs_stats_dtype (bookrl.command_config.OBS_STATS_DTYPES) as a torch dtype."""
    return {"float32": torch.float32, "float64": torch.float64}[str(name)]


def check_stats_dtype(norm: RunningObsNorm, configured: str, path) -> None:
    """A resumed run goes on in its statistics' own dtype: train.obs_stats_dtype must name it."""
    have = str(norm.dtype_in_use).removeprefix("torch.")
    if have != configured:
        raise BookRLError(
            f"train.obs_stats_dtype={configured} not allowed for this resume: checkpoint '{path}' holds {have} "
            f"observation statistics; resume with train.obs_stats_dtype={have}, or start a new run (init_from converts)"
        )


def obs_normaliser(clip: float = 10.0, dtype: torch.dtype = torch.float32) -> Compose:
    """Running mean/std of the observation, like SB3 VecNormalize (no decay), then clip to [-clip, clip]. dtype: the
    statistics' (train.obs_stats_dtype; a checkpoint's statistics bring their own when loaded)."""
    return Compose(
        RunningObsNorm(in_keys=[OBS_KEY], decay=1.0, reduce_batch_dims=True, stats_dtype=dtype),
        ClipTransform(in_keys=[OBS_KEY], low=-clip, high=clip),
    )


class DoubleObservationNorm(ObservationNorm):
    """TorchRL's ObservationNorm (standard_normal: (obs - loc) / scale) computed in float64 from float64 loc and
    scale, the result rounded to the observation's dtype: what SB3's VecNormalize computes (NumPy, float64, then
    float32). In float32 the rounding of loc alone moved a normalised feature by up to 8e-6 (a feature whose std is
    ~2000x below its mean) and a randomly initialised policy's action by up to 1.3e-5 (measured); this way the
    normalised observations agree to the bit."""

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        return super()._apply_transform(obs.to(torch.float64)).to(obs.dtype)


def affine_obs_normaliser(loc, scale, clip: float) -> Compose:
    """A fixed normalisation (obs - loc) / scale in float64 (DoubleObservationNorm), then clip to [-clip, clip]:
    the frozen form of a normaliser whose statistics are not RunningObsNorm's (a train.learner=sb3 checkpoint: SB3
    VecNormalize's mean and sqrt(var + epsilon), bookrl.sb3.convert)."""
    loc = torch.as_tensor(loc, dtype=torch.float64).clone()
    scale = torch.as_tensor(scale, dtype=torch.float64).clone()
    return Compose(
        DoubleObservationNorm(loc=loc, scale=scale, in_keys=[OBS_KEY], standard_normal=True),
        ClipTransform(in_keys=[OBS_KEY], low=-clip, high=clip),
    )


class AffineObsNorm(nn.Module):
    """RunningObsNorm's normalisation and the clip, frozen at the statistics it was last set from, as a module in
    front of a policy: what collector processes apply (bookrl.collectors). loc and scale are buffers in the
    statistics' dtype (fixed at construction: the collector processes share them), so they travel with the
    policy's weights; set_from computes them as RunningObsNorm does (the same dtype, the same clamp), and forward is
    the same arithmetic, so it equals the running normaliser at those statistics. Identity until set."""

    def __init__(self, clip: float, dim: int = OBS_DIM, dtype: torch.dtype = torch.float32):
        super().__init__()
        self.clip = float(clip)
        self.register_buffer("loc", torch.zeros(dim, dtype=dtype))
        self.register_buffer("scale", torch.ones(dim, dtype=dtype))

    @torch.no_grad()
    def set_from(self, norm: RunningObsNorm) -> None:
        loc, var = norm._loc[OBS_KEY], norm._var[OBS_KEY]  # decay 1: no bias correction
        if loc.dtype != self.loc.dtype:
            raise ValueError(f"statistics in {loc.dtype}, this front holds {self.loc.dtype}")
        var = torch.maximum(var, loc.pow(2)) - loc.pow(2)
        self.loc.copy_(loc)
        self.scale.copy_(var.sqrt().clamp_min(norm.eps))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return ((obs.to(self.loc.dtype) - self.loc) / self.scale).to(obs.dtype).clamp(-self.clip, self.clip)


class MixedPrecisionMLP(MLP):
    """TorchRL's MLP whose output layer always runs in float32.

    Under a bfloat16 CPU autocast (train.precision, the PPO update only) the hidden layers' matrix
    products run in bf16 (on CPUs with AMX tiles ~2.5x faster than fp32 for the update, measured) while
    the outputs (the Gaussian's mean, the value) are computed in fp32 from the bf16 hidden features, so
    log-probabilities and ratios are not rounded to bf16. Without autocast it is exactly TorchRL's MLP
    (same layers, same state_dict keys).
    """

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        if not torch.is_autocast_enabled("cpu"):
            return super().forward(*inputs)
        x = torch.cat([*inputs], -1) if len(inputs) > 1 else inputs[0]
        layers = list(self)
        for layer in layers[:-1]:
            x = layer(x)
        with torch.autocast("cpu", enabled=False):
            return layers[-1](x.float())


def make_actor(
    action_spec,
    hidden=HIDDEN,
    init_std: float = 0.3,
    init_std_release: float = 0.1,
    last_layer_gain: float = 0.0,
    obs_dim: int = OBS_DIM,
    act_dim: int = ACTION_DIM,
) -> ProbabilisticActor:
    """Gaussian policy squashed by tanh into [-1, 1]; state-independent learnable std per dimension.

    last_layer_gain scales the initial weights of the mean head; 0 makes an untrained residual
    exactly zero (deterministic action tanh(0) = 0), so it reproduces the nominal controller.
    The release dimension starts with a smaller std: release is requested above 0.5 and cannot be
    undone, so std 0.3 released at random within ~20 steps (measured: 0 % rollout success).
    """
    mean = MixedPrecisionMLP(in_features=obs_dim, out_features=act_dim, num_cells=list(hidden), activation_class=nn.ReLU)
    last = [m for m in mean.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.mul_(last_layer_gain)
        last.bias.zero_()
    scale = AddStateIndependentNormalScale(act_dim, init_value=math.log(init_std))
    with torch.no_grad():
        scale.state_independent_scale[-1] = math.log(init_std_release)
    net = nn.Sequential(mean, scale)
    module = TensorDictModule(net, in_keys=[OBS_KEY], out_keys=["loc", "scale"])
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
    )


# Rows per policy evaluation in deterministic(): every batch is cut into blocks of this many rows and the last
# block zero-padded, so each matrix product has the same shape whatever the number of scenes. CPU GEMM kernels
# are chosen by shape, and a row's result then depends only on that row: measured, one row alone or among 8
# differs from the same row among 16-256 by up to 1.2e-7, which the physics amplifies into a different
# trajectory (a shipped policy on 8 conditions of controller_3mm: other overlaps with env.num_envs=1 than =8).
POLICY_BLOCK_ROWS = 64


# TorchRL's SafeTanhTransform (TanhNormal's squash) clamps tanh to +-(1 - float32 resolution).
TANH_LIM = 1.0 - float(torch.finfo(torch.float32).resolution)
# How a policy's Gaussian mean becomes its deterministic action (a checkpoint's meta["action_squash"]): tanh, the
# squashed Gaussian of make_actor (TorchRL, and train.learner=sb3 with train.sb3.squash=true); clip, SB3's own
# diagonal Gaussian with its actions clipped to [-1, 1] (train.learner=sb3, train.sb3.squash=false).
ACTION_SQUASHES = ("tanh", "clip")


def mean_network(actor: ProbabilisticActor) -> nn.Module:
    """The mean head of a make_actor actor (ProbabilisticActor -> TensorDictModule(Sequential(mean, scale)))."""
    return actor.module[0].module[0]


def release_std(actor: ProbabilisticActor) -> float:
    """The learned standard deviation of the release column before the squash (state independent)."""
    scale_module = actor.module[0].module[1]
    with torch.no_grad():
        _, scale = scale_module(torch.zeros(1, ACTION_DIM))
    return float(scale[0, RELEASE_COLUMN])


def deterministic(actor, release_noise=None, squash: str = "tanh"):
    """td -> td with the policy's deterministic action, no gradients; a row's action is independent of the batch
    around it (POLICY_BLOCK_ROWS).

    The action is what TorchRL's actor gives under ExplorationType.DETERMINISTIC, TanhNormal's deterministic
    sample: the squash (tanh, clamped at TANH_LIM) of the mean head's output, computed here from the mean head
    alone (bit for bit the same, tested) because building the distribution for every policy call cost ~3 ms, 10x
    the network (measured). Training samples through the ProbabilisticActor itself.

    release_noise (eval.release_action=sampled): td -> (N,) standard normals, one per scene. The release column
    is then sampled as in training, tanh(mean + release_std * noise), and the motion columns stay deterministic.
    The release is a threshold on one column (a_g > 0.5, irreversible), so a mean just under it never releases
    while the trained policy, sampling, does within a few steps (experiments/stalls/results/stalls_10M.md).

    squash="clip" (ACTION_SQUASHES; a policy trained by SB3's own diagonal Gaussian): the mean clipped to [-1, 1],
    what SB3's predict(deterministic=True) returns; a sampled release column is then clip(mean + std * noise)."""
    if squash not in ACTION_SQUASHES:
        raise ValueError(f"squash={squash!r}; allowed: {', '.join(ACTION_SQUASHES)}")
    mean = mean_network(actor)
    sigma = release_std(actor) if release_noise is not None else 0.0

    def act(td):
        obs = td.get(OBS_KEY)
        locs = []
        with torch.no_grad():
            for lo in range(0, obs.shape[0], POLICY_BLOCK_ROWS):
                rows = obs[lo : lo + POLICY_BLOCK_ROWS]
                block = torch.zeros((POLICY_BLOCK_ROWS, *obs.shape[1:]), dtype=obs.dtype)
                block[: len(rows)] = rows
                locs.append(mean(block)[: len(rows)])
            loc = torch.cat(locs)
            if release_noise is not None:
                noise = torch.as_tensor(release_noise(td), dtype=loc.dtype).reshape(-1)
                loc[:, RELEASE_COLUMN] = loc[:, RELEASE_COLUMN] + sigma * noise
        if squash == "clip":
            return td.set("action", loc.clamp(-1.0, 1.0))
        return td.set("action", torch.tanh(loc).clamp(-TANH_LIM, TANH_LIM))

    return act


def make_critic(hidden=HIDDEN, obs_dim: int = OBS_DIM) -> ValueOperator:
    net = MixedPrecisionMLP(in_features=obs_dim, out_features=1, num_cells=list(hidden), activation_class=nn.ReLU)
    return ValueOperator(net, in_keys=[OBS_KEY])
