"""Train the residual (or PPO-only) policy with TorchRL PPO, or with Stable-Baselines3's (train.learner=sb3).

    python -m bookrl.train +experiment=residual
    python -m bookrl.train +experiment=ppo_only train=quick
    python -m bookrl.train -m +experiment=residual seed=0,1,2 hydra/launcher=joblib
    python -m bookrl.train +experiment=residual train.learner=sb3

Collector -> GAE -> replay buffer (SamplerWithoutReplacement) -> ClipPPOLoss, observation
normalisation like SB3 VecNormalize, two-stage curriculum (bookrl.training does the work; with
train.learner=sb3, SB3's PPO on the same task and settings, bookrl.sb3.learner; bookrl.learners picks).
Checkpoints go to <run dir>/checkpoints; the last line printed is the final checkpoint's path.
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from bookrl.cli import cli_guard, hydra_output_dir, run_main
from bookrl.learners import train
from bookrl.run_dir import refuse_a_busy_run_dir


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard(frozen_bank=False)
def main(cfg: DictConfig) -> None:
    path = train(cfg, hydra_output_dir())
    print(str(path))


if __name__ == "__main__":
    cli_guard(refuse_a_busy_run_dir)(sys.argv[1:])  # before Hydra writes into a run dir another training holds
    run_main(main)
