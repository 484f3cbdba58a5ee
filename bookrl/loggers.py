"""A run's scalar logger, one of TorchRL's: CSV (the default; the dynamics figure reads it), TensorBoard or wandb.

logger = make_logger(cfg, run_dir)   # logger.backend: csv -> RUN_DIR/logs, tensorboard -> RUN_DIR/tb, wandb
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from bookrl.errors import require

LOGGER_BACKENDS = ("csv", "tensorboard", "wandb")  # logger.backend


def make_logger(cfg, run_dir: Path):
    from torchrl.record.loggers import CSVLogger

    backend = str(cfg.logger.backend)
    if backend == "csv":
        return CSVLogger(exp_name="logs", log_dir=str(run_dir))
    if backend == "tensorboard":  # event files under RUN_DIR/tb: tensorboard --logdir outputs/runs
        from torchrl.record.loggers import TensorboardLogger

        return TensorboardLogger(exp_name="tb", log_dir=str(run_dir))
    require(backend == "wandb", f"logger '{backend}' unknown; allowed: {', '.join(LOGGER_BACKENDS)}")
    from torchrl.record.loggers import WandbLogger

    return WandbLogger(
        exp_name=run_dir.name,
        save_dir=str(run_dir),
        project=str(cfg.logger.project),
        offline=bool(cfg.logger.offline),
        config=OmegaConf.to_container(cfg, resolve=True),
    )
