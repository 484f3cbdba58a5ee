"""Training with Stable-Baselines3's PPO (train.learner=sb3): the same task, settings, logs and checkpoints as TorchRL's.

    path = train(cfg, run_dir)   # to cfg.train.total_frames; checkpoints in run_dir/checkpoints, the last one's path

One InsertionTask of train.num_envs scenes (built as TorchRL training builds its env) as an SB3 VecEnv, SB3's
VecNormalize on the observations (clip train.obs_clip, no reward normalisation), SB3's PPO with the train.* settings
(bookrl.sb3.policy). SB3's learn() runs one batch at a time (its own documented way to train in steps, with
reset_num_timesteps=False), so that between batches, never inside a rollout, this loop does what bookrl.training's
does with the same functions: the curriculum switch, the episode statistics and logs, the checkpoints, the periodic
evaluation of the converted policy, the stop on SIGINT / SIGTERM, and at the end train_summary.json and the figure.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import OmegaConf
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecNormalize

from bookrl import checkpoint as ckpt
from bookrl.errors import require
from bookrl.factory import make_task
from bookrl.loggers import make_logger
from bookrl.resume import init_state, resume_state, resumed_config, trim_scalar_logs
from bookrl.run_dir import checkpoint_path, run_dir_lock, source_commit
from bookrl.run_monitor import EpisodeStats, Progress, StopFlag
from bookrl.sb3 import convert
from bookrl.sb3.logs import PPOScalars, log_batch
from bookrl.sb3.policy import make_model
from bookrl.sb3.vec_env import InsertionVecEnv
from bookrl.training import Sizes, advance_curriculum, checkpoint_and_evaluate, evaluate_frozen, finish, train_sizes


@dataclass
class SB3Run:
    """What one SB3 training run holds: SB3's model on its normalised VecEnv, the bookrl view of its actor, logger,
    frame count; the attributes and methods bookrl.training's checkpoint, evaluation and finish steps use."""

    cfg: Any
    run_dir: Path
    sizes: Sizes
    model: Any  # stable_baselines3.PPO
    venv: Any  # VecNormalize(InsertionVecEnv)
    actor: Any  # bookrl.sb3.convert.ActorView
    writer: Any  # bookrl.sb3.logs.PPOScalars: the last update's ppo/* values
    logger: Any
    stats: EpisodeStats
    meta: dict
    frames: int
    record: dict

    @property
    def task(self):
        return self.venv.venv.task

    @property
    def stream(self):
        return self.task.stream

    def set_stage(self, stage: str) -> None:
        self.stream.set_curriculum(stage=stage)

    @property
    def last_path(self) -> Path:
        return checkpoint_path(self.run_dir)

    @property
    def switch_frame(self) -> int:
        return int(float(self.cfg.train.curriculum.switch_frac) * self.sizes.total_frames)

    def save(self, path) -> Path:
        payload = convert.training_payload(
            self.model, self.venv, self.actor, self.task, self.frames, self.meta, self.record, episodes=self.stats.episodes
        )
        return ckpt.save(path, payload)

    def evaluate(self) -> float:
        """The deterministic policy as a checkpoint of it acts (bookrl.policy.deterministic with its action squash,
        observations normalised by VecNormalize's current statistics, frozen) on train.eval_n conditions."""
        from bookrl.policy import deterministic

        norm = convert.frozen_normaliser(self.venv, float(self.cfg.train.obs_clip))
        act = deterministic(self.actor.synced(), squash=self.meta["action_squash"])
        return evaluate_frozen(self.cfg, act, norm, self.logger, self.frames)


def check_settings(t) -> None:
    """The train.* settings SB3's PPO cannot take, refused in one line before anything is built."""
    require(
        str(t.loss_critic_type) == "l2",
        f"train.loss_critic_type={t.loss_critic_type}: train.learner=sb3's value loss is SB3's MSE; "
        "use train.loss_critic_type=l2",
    )
    require(
        str(t.precision) != "bf16",
        "train.precision=bf16 is the torchrl learner's; train.learner=sb3 updates in fp32 (train.precision=auto or fp32)",
    )


def train(cfg, run_dir: Path) -> Path:
    """Train with SB3 to train.total_frames (resuming from cfg.resume or the run dir's last.pt); the last
    checkpoint's path. The run dir is locked while this writes it (bookrl.run_dir.run_dir_lock)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with run_dir_lock(run_dir):
        return _train_locked(cfg, run_dir)


def _train_locked(cfg, run_dir: Path) -> Path:
    check_settings(cfg.train)
    mode, sizes = train_sizes(cfg)
    commit = source_commit()
    resume, state = resume_state(cfg, checkpoint_path(run_dir), mode)
    source = init_state(cfg, mode) if state is None and cfg.init_from is not None else None
    print(f"run dir: {run_dir}\ncheckpoints: {checkpoint_path(run_dir).parent}", flush=True)
    torch.manual_seed(int(cfg.seed))
    np.random.seed(int(cfg.seed))
    task = make_task(cfg, num_envs=sizes.num_envs, contact_metrics=False)  # as bookrl.training builds its env
    try:  # anything failing before the loop's own try/finally must still close the workers
        run = build_run(cfg, run_dir, task, mode, sizes, state, resume, source)
        if sizes.total_frames - run.frames <= 0:
            path = run.save(run.last_path)
            run.venv.close()
            return path
    except BaseException:
        task.close()
        raise
    path, progress, stopped = train_loop(run)
    return finish(run, progress, path, stopped, commit)


def build_run(cfg, run_dir: Path, task, mode: str, sizes: Sizes, state, resume, source=None) -> SB3Run:
    """SB3's model on the normalised VecEnv over `task`, restored from `state` (a checkpoint) if given, else with
    the networks and observation statistics of `source` (cfg.init_from's checkpoint) if given."""
    t = cfg.train
    venv = VecNormalize(
        InsertionVecEnv(task), training=True, norm_obs=True, norm_reward=False, clip_obs=float(t.obs_clip), gamma=float(t.gamma)
    )
    model = make_model(t, venv, int(cfg.seed))
    writer = PPOScalars(float(t.entropy_coeff), float(t.critic_coeff))
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    actor = convert.ActorView(model.policy, t.hidden)
    frames, record = 0, OmegaConf.to_container(cfg, resolve=True)
    if state is not None:
        frames = convert.restore_training(state, model, venv, actor, task)
        record = resumed_config(cfg, state, resume)
        dropped = trim_scalar_logs(run_dir / "logs", frames)
        print(f"resumed from {resume} at {frames} frames", flush=True)
        if dropped:
            print(f"logs: {dropped} scalar rows after {frames} frames dropped (logged after that checkpoint)", flush=True)
    elif source is not None:
        convert.restore_networks(source, model, venv, actor)
        print(f"initialised from {cfg.init_from} ({int(source['frames'])} frames); training starts at 0", flush=True)
    squash = "tanh" if bool(t.sb3.squash) else "clip"
    run = SB3Run(
        cfg,
        run_dir,
        sizes,
        model,
        venv,
        actor,
        writer,
        logger=make_logger(cfg, run_dir),
        stats=EpisodeStats(int(t.trailing_frames), int(cfg.env.shelf.num_locations)),
        meta=ckpt.policy_meta(mode, t.hidden, float(t.obs_clip), str(cfg.robot.name), learner="sb3", action_squash=squash),
        frames=frames,
        record=record,
    )
    if state is not None:
        run.stats.episodes.extend(tuple(e) for e in state.get("episode_window", ()))
    task.stream.set_curriculum(stage="broad" if frames >= run.switch_frame else "narrow")
    return run


class BatchTimer(BaseCallback):
    """Notes when a batch's collection ends, and runs the update after it on `threads` intra-op threads
    (train.torch_threads; collection keeps the one thread the task sets, as in bookrl.training)."""

    def __init__(self, threads: int):
        super().__init__()
        self.threads = int(threads)
        self.collected_at, self.threads_before = 0.0, torch.get_num_threads()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.collected_at, self.threads_before = time.time(), torch.get_num_threads()
        torch.set_num_threads(self.threads)


def train_loop(run: SB3Run):
    """One SB3 batch (rollout + update) at a time until train.total_frames or a signal asks to stop; the VecEnv is
    closed and last.pt written on the way out, whatever happens. (last.pt, progress, stopped by a signal)"""
    t = run.cfg.train
    stop = StopFlag()
    progress = Progress.starting_at(run.frames, t)
    timer = BatchTimer(int(t.torch_threads))
    t_collect, interrupted, i = time.time(), False, 0
    try:
        while run.frames < run.sizes.total_frames:
            perf = {"collected_broad": float(run.stream.stage == "broad")}
            run.model.learn(run.sizes.frames_per_batch, callback=timer, reset_num_timesteps=False, log_interval=None)
            torch.set_num_threads(timer.threads_before)
            run.model.logger.dump(step=int(run.model.num_timesteps))  # SB3's train/* into run.writer
            run.frames = int(run.model.num_timesteps)
            run.stats.add_episodes(run.frames, *run.venv.venv.drain_episodes())
            perf.update(collect_s=timer.collected_at - t_collect, update_s=time.time() - timer.collected_at)
            advance_curriculum(run)
            progress.tps = (run.frames - progress.frames_start) / max(time.time() - progress.t_start, 1e-9)
            scalars = run.stats.scalars()
            rewards = run.venv.venv.drain_rewards()
            if i % int(t.log_every_batches) == 0:
                log_batch(run, scalars, rewards, perf, progress.tps)
            progress.show(run.sizes.frames_per_batch, scalars)
            checkpoint_and_evaluate(run, progress)
            if stop.stop:
                break
            t_collect, i = time.time(), i + 1
    except KeyboardInterrupt:  # a second signal: given up at once, but the batches trained so far are kept
        interrupted = True
        raise
    finally:
        stop.restore()
        progress.close()
        path = run.save(run.last_path)
        run.venv.close()
        if interrupted:
            print(f"last.pt written at {run.frames} frames: {path}", file=sys.stderr)
    return path, progress, stop.stop
