"""The PPO learners training can run (train.learner), and the one entry that picks between them.

    path = train(cfg, run_dir)   # train.learner: torchrl (bookrl.training) | sb3 (bookrl.sb3.learner)

Both read the same train.* settings, build the task the same way, log the same scalars and write checkpoints of
bookrl's format (meta["learner"] says which wrote one). Light to import: each learner loads with its first run.
The allowed values of train.learner are bookrl.command_config.LEARNERS.
"""

from __future__ import annotations

from pathlib import Path


def train(cfg, run_dir: Path) -> Path:
    """Train with cfg.train.learner to train.total_frames; the last checkpoint's path (bookrl.training.train)."""
    from bookrl.resume import learner_of_cfg

    if learner_of_cfg(cfg) == "sb3":
        from bookrl.sb3.learner import train as train_sb3

        return train_sb3(cfg, run_dir)
    from bookrl.training import train as train_torchrl

    return train_torchrl(cfg, run_dir)
