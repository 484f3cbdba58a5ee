"""The task and the TorchRL env of a composed config: what commands, library code, scripts and tests build."""

from __future__ import annotations

from bookrl.robot import robot_from_cfg


def make_task(
    cfg,
    num_envs: int | None = None,
    mode: str | None = None,
    seed: int | None = None,
    contact_metrics: bool | None = None,
    pools=None,
):
    """contact_metrics=False turns env.contact.metrics off where nothing but the measurement needs them (training
    collects without them: they cost time); the task's verdict and reward keep them on when they judge overlap
    (bookrl.task.verdict.needs_contacts). pools: a bookrl.sim.pool_cache.ScenePools to take the scene pool from (None =
    the task builds its own)."""
    from bookrl.insertion import InsertionTask
    from bookrl.task.verdict import needs_contacts

    robot = robot_from_cfg(cfg.robot)
    env_cfg = cfg.env.copy()
    if num_envs is not None:
        env_cfg.num_envs = int(num_envs)
    if contact_metrics is not None:
        env_cfg.contact.metrics = bool(contact_metrics) or needs_contacts(env_cfg)
    return InsertionTask(
        robot,
        env_cfg,
        cfg.nominal,
        mode or str(cfg.controller.mode),
        seed=int(cfg.seed if seed is None else seed),
        pools=pools,
    )


def make_env(cfg, **kwargs):
    from bookrl.env import BookInsertionEnv

    return BookInsertionEnv(make_task(cfg, **kwargs))
