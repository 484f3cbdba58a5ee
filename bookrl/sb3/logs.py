"""SB3's PPO diagnostics under bookrl's scalar names, and one batch's scalars to the run's logger.

    writer = PPOScalars(ent_coef, vf_coef); model.set_logger(Logger(None, [writer]))
    model.logger.dump(step)          # after an update: writer.latest holds its ppo/* values
    log_batch(run, scalars, rewards, perf, tps)

SB3's logger writes stdout / CSV / TensorBoard files of its own; a KVWriter as its only output hands its values to
bookrl's logger instead (bookrl.loggers.make_logger: CSV, TensorBoard or wandb), under the names TorchRL's learner
logs (bookrl.ppo.PPO_DIAGNOSTICS), at the same step (transitions so far).
"""

from __future__ import annotations

from stable_baselines3.common.logger import KVWriter

from bookrl.task.reward import TERMS
from bookrl.training import log_with_timing


def ppo_scalars(values: dict, ent_coef: float, vf_coef: float) -> dict:
    """SB3's train/* of one update as bookrl's ppo/* names (without the prefix), each the quantity TorchRL's
    ClipPPOLoss reports under it: loss_critic and loss_entropy are the terms added to the loss (SB3 reports them
    before their coefficients), entropy the policy's mean entropy (for the tanh-squashed Gaussian, SB3's estimate
    -log_prob, having no closed form). SB3's approx_kl is that of the update's last epoch; its explained_variance is
    the rollout's values against their returns, before the update."""
    out = {}
    if "train/policy_gradient_loss" in values:
        out["loss_objective"] = float(values["train/policy_gradient_loss"])
    if "train/value_loss" in values:
        out["loss_critic"] = vf_coef * float(values["train/value_loss"])
    if "train/entropy_loss" in values:  # SB3: -mean(entropy)
        out["loss_entropy"] = ent_coef * float(values["train/entropy_loss"])
        out["entropy"] = -float(values["train/entropy_loss"])
    for sb3_key, key in (
        ("train/approx_kl", "kl_approx"),
        ("train/clip_fraction", "clip_fraction"),
        ("train/explained_variance", "explained_variance"),
    ):
        if sb3_key in values:
            out[key] = float(values[sb3_key])
    return out


class PPOScalars(KVWriter):
    """An SB3 logger output keeping the last dump's PPO diagnostics as ppo_scalars names (`latest`)."""

    def __init__(self, ent_coef: float, vf_coef: float):
        self.ent_coef, self.vf_coef = float(ent_coef), float(vf_coef)
        self.latest: dict = {}

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        self.latest = ppo_scalars(key_values, self.ent_coef, self.vf_coef)

    def close(self) -> None:
        pass


def log_batch(run, scalars: dict, rewards: dict, perf: dict, tps: float) -> None:
    """One batch's scalars (rollout statistics, PPO diagnostics, reward terms, timing, stage), named and stepped
    as bookrl.training.log_batch logs TorchRL's."""
    for k, v in run.writer.latest.items():
        scalars[f"ppo/{k}"] = v
    for k in (*TERMS, "total"):
        if k in rewards:
            scalars[f"reward/{k}"] = float(rewards[k])
    log_with_timing(run, scalars, perf, tps)
