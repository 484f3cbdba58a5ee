"""Training of the residual (or PPO-only) policy with TorchRL PPO (python -m bookrl.train is the command).

    path = train(cfg, run_dir)   # to cfg.train.total_frames; checkpoints in run_dir/checkpoints, the last one's path

Collector (one in this process, or several collector processes: bookrl.collectors) -> GAE -> replay buffer
(SamplerWithoutReplacement) -> ClipPPOLoss, observation normalisation like SB3 VecNormalize, two-stage curriculum,
periodic checkpoints and evaluation.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from bookrl import checkpoint as ckpt
from bookrl.collectors import make_source
from bookrl.command_config import check_frames_per_batch
from bookrl.errors import positive_int, require
from bookrl.factory import make_env
from bookrl.loggers import make_logger
from bookrl.ppo import intra_op_threads, make_ppo, ppo_update
from bookrl.resume import init_state, resume_state, resumed_config, trim_scalar_logs
from bookrl.robot import robot_from_cfg
from bookrl.run_dir import checkpoint_path, run_dir_lock, source_commit
from bookrl.run_monitor import EpisodeStats, Progress, StopFlag
from bookrl.task.reward import TERMS

EVAL_MAX_ENVS = 64  # scenes of the periodic evaluation (fewer when train.eval_n is smaller)


@dataclass(frozen=True)
class Sizes:
    """A run's batch geometry (checked by train_sizes)."""

    num_envs: int
    frames_per_batch: int
    total_frames: int
    minibatch: int


@dataclass
class Run:
    """What one training run holds: normalised env, networks, PPO pieces, logger, frame count."""

    cfg: DictConfig
    run_dir: Path
    sizes: Sizes
    source: Any  # where the transitions come from (bookrl.collectors): the env or the collectors, the obs statistics
    actor: Any
    critic: Any
    loss_module: Any
    gae: Any
    optim: Any
    params: list  # the loss module's parameters (optimised, gradient-clipped)
    buffer: Any  # one batch, sampled in minibatches without replacement
    logger: Any
    stats: EpisodeStats
    meta: dict  # the checkpoints' meta (ckpt.policy_meta)
    frames: int  # transitions trained on so far
    record: dict  # the configuration its checkpoints record (a resumed run's own: bookrl.resume.resumed_config)

    @property
    def stream(self):
        """The scenario stream's state (its curriculum stage, its row counter)."""
        return self.source.stream

    def set_stage(self, stage: str) -> None:
        self.source.set_stage(stage, self.frames)

    @property
    def last_path(self) -> Path:
        return checkpoint_path(self.run_dir)

    @property
    def switch_frame(self) -> int:
        """Frame count from which the curriculum samples broad perturbations."""
        return int(float(self.cfg.train.curriculum.switch_frac) * self.sizes.total_frames)

    def save(self, path) -> Path:
        return ckpt.save(
            path,
            ckpt.training_payload(
                self.actor,
                self.critic,
                self.optim,
                self.source.obs_norm,
                self.stream,
                self.frames,
                self.meta,
                self.record,
                episodes=self.stats.episodes,
            ),
        )

    def evaluate(self) -> float:
        """The periodic evaluation of the policy as it is now (evaluate_policy)."""
        return evaluate_policy(self.cfg, self.actor, self.source.obs_norm, self.logger, self.frames)


def train_sizes(cfg) -> tuple[str, Sizes]:
    """(controller mode, batch geometry), checked before anything is built."""
    t = cfg.train
    mode = str(cfg.controller.mode)
    require(mode in ("residual", "ppo_only"), f"controller '{mode}' is not trained; use +experiment=residual or ppo_only")
    num_envs = positive_int(t.num_envs, "train.num_envs")
    frames_per_batch = positive_int(t.frames_per_batch, "train.frames_per_batch")
    total_frames = positive_int(t.total_frames, "train.total_frames")
    check_frames_per_batch(frames_per_batch, num_envs)
    minibatch = min(positive_int(t.minibatch_size, "train.minibatch_size"), frames_per_batch)
    return mode, Sizes(num_envs, frames_per_batch, total_frames, minibatch)


def build_run(cfg, run_dir: Path, source, mode: str, sizes: Sizes, state, resume, init=None) -> Run:
    """Networks and PPO pieces on `source` (bookrl.collectors), restored from `state` (a checkpoint) if given, else
    with the networks and observation statistics of `init` (cfg.init_from's checkpoint) if given."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement

    from bookrl.policy import check_stats_dtype, make_actor, make_critic, stats_dtype

    t = cfg.train
    actor = make_actor(
        source.action_spec,
        hidden=tuple(t.hidden),
        init_std=float(t.init_std),
        init_std_release=float(t.init_std_release),
        last_layer_gain=float(t.last_layer_gain),
    )
    critic = make_critic(hidden=tuple(t.hidden))
    source.prepare()  # local: the env's first reset, which initialises the normaliser's statistics shapes
    # make_ppo draws no random numbers and its loss holds the networks' own parameters, so restoring
    # after it (the optimiser needs to exist) leaves the same state as restoring right after env.reset
    loss_module, gae, optim, params = make_ppo(t, actor, critic)
    frames, record = 0, OmegaConf.to_container(cfg, resolve=True)
    if state is not None:
        frames = ckpt.restore_training(state, actor, critic, optim, source.obs_norm, source.stream)
        record = resumed_config(cfg, state, resume)
        check_stats_dtype(source.obs_norm[0], str(t.obs_stats_dtype), resume)
        dropped = trim_scalar_logs(run_dir / "logs", frames)
        print(f"resumed from {resume} at {frames} frames", flush=True)
        if dropped:
            print(f"logs: {dropped} scalar rows after {frames} frames dropped (logged after that checkpoint)", flush=True)
    elif init is not None:
        ckpt.restore_networks(init, actor, critic, source.obs_norm)
        source.obs_norm[0].cast_stats(stats_dtype(t.obs_stats_dtype))  # a new run: its own dtype from here on
        print(f"initialised from {cfg.init_from} ({int(init['frames'])} frames); training starts at 0", flush=True)
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(sizes.frames_per_batch), sampler=SamplerWithoutReplacement(), batch_size=sizes.minibatch
    )
    run = Run(
        cfg,
        run_dir,
        sizes,
        source,
        actor,
        critic,
        loss_module,
        gae,
        optim,
        params,
        buffer,
        logger=make_logger(cfg, run_dir),
        stats=EpisodeStats(int(t.trailing_frames), int(cfg.env.shelf.num_locations)),
        meta=ckpt.policy_meta(mode, t.hidden, float(t.obs_clip), str(cfg.robot.name)),
        frames=frames,
        record=record,
    )
    if state is not None:  # checkpoints from before the key: the window starts empty
        run.stats.episodes.extend(tuple(e) for e in state.get("episode_window", ()))
    run.set_stage("broad" if frames >= run.switch_frame else "narrow")
    return run


def train(cfg: DictConfig, run_dir: Path) -> Path:
    """Train to train.total_frames (resuming from cfg.resume or the run dir's last.pt); the last checkpoint's path.
    The run dir is locked for as long as this writes it (run_dir_lock): a second training into it stops at once.
    This is train.learner=torchrl's; bookrl.learners.train runs either learner."""
    learner = str(cfg.train.get("learner", "torchrl"))
    require(learner == "torchrl", f"train.learner={learner}: bookrl.training trains with TorchRL; use bookrl.learners.train")
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with run_dir_lock(run_dir):
        return _train_locked(cfg, run_dir)


def _train_locked(cfg: DictConfig, run_dir: Path) -> Path:
    mode, sizes = train_sizes(cfg)
    commit = source_commit()
    resume, state = resume_state(cfg, checkpoint_path(run_dir), mode)
    init = init_state(cfg, mode) if state is None and cfg.init_from is not None else None
    print(f"run dir: {run_dir}\ncheckpoints: {checkpoint_path(run_dir).parent}", flush=True)
    torch.manual_seed(int(cfg.seed))
    np.random.seed(int(cfg.seed))
    source = make_source(cfg, sizes)
    try:  # anything failing before the training loop's own try/finally must still close the workers
        run = build_run(cfg, run_dir, source, mode, sizes, state, resume, init)
        remaining = sizes.total_frames - run.frames
        if remaining <= 0:
            path = run.save(run.last_path)
            source.close()
            return path
        source.start(run.actor, remaining, run.frames)
    except BaseException:
        source.close()
        raise
    path, progress, stopped = train_loop(run)
    return finish(run, progress, path, stopped, commit)


def train_loop(run: Run):
    """Collect + update batch after batch until the source is done or a signal asks to stop; last.pt is written
    and the source closed on the way out, whatever happens. (last.pt, progress, stopped by a signal)"""
    t = run.cfg.train
    stop = StopFlag()
    progress = Progress.starting_at(run.frames, t)
    t_collect = time.time()  # start of the next batch's collection (bench.mode=train reads perf/collect_s)
    interrupted = False
    try:
        for i, batch in enumerate(run.source.batches()):
            t_update = time.time()
            perf = {"collect_s": t_update - t_collect, "collected_broad": float(run.stream.stage == "broad")}
            run.frames += batch.numel()
            run.stats.add(run.frames, batch)
            with intra_op_threads(int(t.torch_threads)):
                diag = ppo_update(run, batch)
            run.source.after_update()
            perf["update_s"] = time.time() - t_update
            advance_curriculum(run)
            progress.tps = (run.frames - progress.frames_start) / max(time.time() - progress.t_start, 1e-9)
            scalars = run.stats.scalars()
            if i % int(t.log_every_batches) == 0:
                log_batch(run, scalars, diag, batch, perf, progress.tps)
            progress.show(batch.numel(), scalars)
            checkpoint_and_evaluate(run, progress)
            if stop.stop:
                break
            t_collect = time.time()
    except KeyboardInterrupt:  # a second signal: given up at once, but the batches trained so far are kept
        interrupted = True
        raise
    finally:
        stop.restore()
        progress.close()
        path = run.save(run.last_path)
        run.source.close()
        if interrupted:
            print(f"last.pt written at {run.frames} frames: {path}", file=sys.stderr)
    return path, progress, stop.stop


def advance_curriculum(run: Run) -> None:
    if run.stream.stage == "narrow" and run.frames >= run.switch_frame:
        run.set_stage("broad")
        print(f"\ncurriculum: broad perturbations from {run.frames} frames", file=sys.stderr)


def log_batch(run: Run, scalars: dict, diag: dict, batch, perf: dict, tps: float) -> None:
    """One batch's scalars (rollout statistics, PPO diagnostics, reward terms, timing, stage) to the logger."""
    for k, v in diag.items():
        scalars[f"ppo/{k}"] = float(np.mean(v))
    nxt = batch["next"]
    for k in TERMS:
        scalars[f"reward/{k}"] = float(nxt[f"reward_{k}"].mean())
    scalars["reward/total"] = float(nxt["reward"].mean())
    log_with_timing(run, scalars, perf, tps)


def log_with_timing(run, scalars: dict, perf: dict, tps: float) -> None:
    """A batch's scalars with its timing and curriculum stage, to the run's logger at step run.frames (both learners)."""
    scalars["perf/transitions_per_s"] = tps
    for k in ("update_s", "collect_s", "collected_broad"):
        scalars[f"perf/{k}"] = perf[k]
    scalars["curriculum/broad"] = float(run.stream.stage == "broad")
    for k, v in scalars.items():
        run.logger.log_scalar(k, v, step=run.frames)


def checkpoint_and_evaluate(run: Run, progress: Progress) -> None:
    """The periodic checkpoint (frames_<n>.pt and last.pt) and evaluation, when their frame counts are reached."""
    t = run.cfg.train
    if run.frames >= progress.next_ckpt:
        run.save(checkpoint_path(run.run_dir, run.frames))
        run.save(run.last_path)
        progress.next_ckpt += int(t.checkpoint_every_frames)
    if progress.next_eval is not None and run.frames >= progress.next_eval:
        run.evaluate()
        progress.evaluated_at = run.frames
        progress.next_eval += int(t.eval_every_frames)


def finish(run: Run, progress: Progress, path: Path, stopped: bool, commit: str) -> Path:
    """Final evaluation (unless stopped by a signal or just evaluated), train_summary.json, the dynamics figure."""
    if not stopped and int(run.cfg.train.eval_n) > 0 and progress.evaluated_at != run.frames:
        run.evaluate()
    summary = {
        "frames": run.frames,
        "frames_start": progress.frames_start,  # > 0 for a resumed chunk (tools/park_run.py sums chunks)
        "wall_s": round(time.time() - progress.t_start, 1),
        "transitions_per_s": round(progress.tps, 1),
        "commit": commit,  # the code that ran this run (or chunk of it)
        **{k: v for k, v in run.stats.scalars().items() if k == "rollout/success_trailing"},
    }
    (run.run_dir / "train_summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary), file=sys.stderr)
    if str(run.cfg.logger.backend) == "csv":  # the paper's four panels from this run's logs
        from bookrl.analysis.figures import load_csv_scalars, training_dynamics

        png, _ = training_dynamics(load_csv_scalars(run.run_dir / "logs"), run.run_dir)
        print(f"training dynamics: {png}", file=sys.stderr)
    return path


def evaluate_policy(cfg, actor, obs_norm, logger, frames):
    """Deterministic policy on a small frozen bank, normalised with a frozen copy of the statistics obs_norm holds."""
    from bookrl.policy import deterministic, obs_normaliser

    norm = obs_normaliser(float(cfg.train.obs_clip))
    norm.load_state_dict(obs_norm.state_dict())
    norm[0].freeze()
    return evaluate_frozen(cfg, deterministic(actor), norm, logger, frames)


def evaluate_frozen(cfg, act, norm, logger, frames):
    """act (td -> td with a deterministic "action") on the first train.eval_n conditions of train.eval_bank, its
    observations normalised by the frozen transform norm; eval/success logged at step `frames`, and returned."""
    from torchrl.envs import TransformedEnv

    from bookrl import banks
    from bookrl.episodes import run_episodes
    from bookrl.scenario import take

    t = cfg.train
    rows, _ = banks.load(str(t.eval_bank), cfg.env, robot_from_cfg(cfg.robot).dof)
    rows = take(rows, slice(0, int(t.eval_n)))
    env = TransformedEnv(make_env(cfg, num_envs=min(int(t.eval_n), EVAL_MAX_ENVS)), norm)
    try:
        res = run_episodes(env, act, rows)
    finally:
        env.close()
    rate = float(np.mean([r["success"] for r in res]))
    logger.log_scalar("eval/success", rate, step=frames)
    print(f"\neval at {frames} frames: success {rate:.3f} on {len(res)} conditions of {t.eval_bank}", file=sys.stderr)
    return rate
