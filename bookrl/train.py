"""Train the residual (or PPO-only) policy with TorchRL PPO.

    python -m bookrl.train +experiment=residual
    python -m bookrl.train +experiment=ppo_only train=quick
    python -m bookrl.train -m +experiment=residual seed=0,1,2 hydra/launcher=joblib

Collector -> GAE -> replay buffer (SamplerWithoutReplacement) -> ClipPPOLoss, observation
normalisation like SB3 VecNormalize, two-stage curriculum. Checkpoints go to <run dir>/checkpoints;
the last line printed is the final checkpoint's path.
"""
from __future__ import annotations

import collections
import json
import signal
import sys
import time
from pathlib import Path

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from bookrl import checkpoint as ckpt
from bookrl.cli import run_main, hydra_output_dir, make_env, positive_int
from bookrl.errors import cli_guard, require
from bookrl.task.reward import TERMS
from bookrl.task.success import FAILURE_MODES


class EpisodeStats:
    """Finished on-policy episodes in a trailing window of frames (the paper: last 1M transitions)."""

    def __init__(self, window_frames: int, num_locations: int):
        self.window = int(window_frames)
        self.num_locations = num_locations
        self.episodes = collections.deque()   # (frame, success, mode, slot, length)

    def add(self, frame: int, batch) -> int:
        nxt = batch["next"]
        done = nxt["done"].reshape(-1)
        if not done.any():
            return 0
        succ = nxt["success"].reshape(-1)[done].numpy()
        mode = nxt["failure_mode"].reshape(-1)[done].numpy()
        slot = nxt["slot_index"].reshape(-1)[done].numpy()
        length = nxt["episode_steps"].reshape(-1)[done].numpy()
        for s, m, k, n in zip(succ, mode, slot, length):
            self.episodes.append((frame, bool(s), int(m), int(k), int(n)))
        while self.episodes and self.episodes[0][0] < frame - self.window:
            self.episodes.popleft()
        return int(done.sum())

    def scalars(self) -> dict:
        if not self.episodes:
            return {}
        e = np.array([x[1:] for x in self.episodes])
        succ, mode, slot, length = e[:, 0].astype(bool), e[:, 1], e[:, 2], e[:, 3]
        out = {"rollout/success_trailing": float(succ.mean()), "rollout/episodes_trailing": float(len(succ))}
        failed = mode[~succ]
        for i, name in enumerate(FAILURE_MODES[1:], start=1):
            out[f"rollout/failure_frac/{name}"] = float(np.mean(failed == i)) if len(failed) else 0.0
        for k in range(self.num_locations):
            if np.any(slot == k):
                out[f"rollout/success_loc/{k}"] = float(succ[slot == k].mean())
        if succ.any():
            out["rollout/success_length"] = float(length[succ].mean())
        return out


class StopFlag:
    """SIGINT / SIGTERM: finish the current batch, write a checkpoint, exit cleanly."""

    def __init__(self):
        self.stop = False
        self._prev = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._prev[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum, frame):
        if self.stop:   # second signal: give up at once
            signal.signal(signum, self._prev[signum])
            raise KeyboardInterrupt
        self.stop = True
        print(f"\nsignal {signum}: checkpointing after this batch", file=sys.stderr)

    def restore(self):
        for sig, handler in self._prev.items():
            signal.signal(sig, handler)


def make_logger(cfg, run_dir: Path):
    from torchrl.record.loggers import CSVLogger

    backend = str(cfg.logger.backend)
    if backend == "csv":
        return CSVLogger(exp_name="logs", log_dir=str(run_dir))
    if backend == "tensorboard":   # event files under RUN_DIR/tb: tensorboard --logdir outputs/runs
        from torchrl.record.loggers import TensorboardLogger

        return TensorboardLogger(exp_name="tb", log_dir=str(run_dir))
    require(backend == "wandb", f"logger '{backend}' unknown; allowed: csv, tensorboard, wandb")
    from torchrl.record.loggers import WandbLogger

    return WandbLogger(exp_name=run_dir.name, save_dir=str(run_dir), project=str(cfg.logger.project),
                       offline=bool(cfg.logger.offline), config=OmegaConf.to_container(cfg, resolve=True))


def train(cfg: DictConfig, run_dir: Path) -> Path:
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
    from torchrl.envs import TransformedEnv
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE

    from bookrl.evaluate import run_episodes
    from bookrl.policy import make_actor, make_critic, obs_normaliser

    t = cfg.train
    mode = str(cfg.controller.mode)
    require(mode in ("residual", "ppo_only"), f"controller '{mode}' is not trained; use +experiment=residual or ppo_only")
    num_envs = positive_int(t.num_envs, "train.num_envs")
    frames_per_batch = positive_int(t.frames_per_batch, "train.frames_per_batch")
    total_frames = positive_int(t.total_frames, "train.total_frames")
    require(frames_per_batch % num_envs == 0, f"train.frames_per_batch={frames_per_batch} must be a multiple of train.num_envs={num_envs}")
    minibatch = min(positive_int(t.minibatch_size, "train.minibatch_size"), frames_per_batch)
    ckpt_dir = run_dir / "checkpoints"
    last_path = ckpt_dir / "last.pt"
    resume = cfg.resume if cfg.resume is not None else (last_path if last_path.exists() else None)
    state = None
    if resume is not None:
        state = ckpt.load(resume)
        ckpt.check_compatible(state, resume, mode, hidden=list(t.hidden))
    print(f"run dir: {run_dir}\ncheckpoints: {ckpt_dir}", flush=True)

    torch.manual_seed(int(cfg.seed))
    np.random.seed(int(cfg.seed))
    # The collector does not pay for contact-fidelity metrics (a contact query per substep, ~7 % of a
    # physics step); the periodic evaluation measures them.
    base = make_env(cfg, num_envs=num_envs, contact_metrics=False)
    try:   # anything failing before the training loop's own try/finally must still close the workers
        task = base.task
        env = TransformedEnv(base, obs_normaliser(float(t.obs_clip)))
        actor = make_actor(env.action_spec, hidden=tuple(t.hidden), init_std=float(t.init_std),
                           init_std_release=float(t.init_std_release), last_layer_gain=float(t.last_layer_gain))
        critic = make_critic(hidden=tuple(t.hidden))
        frames = 0
        switch_frame = int(float(t.curriculum.switch_frac) * total_frames)
        env.reset()   # initialises the normaliser's statistics shapes
        loss_module = ClipPPOLoss(actor, critic, clip_epsilon=float(t.clip_epsilon), entropy_bonus=True,
                                  entropy_coeff=float(t.entropy_coeff), critic_coeff=float(t.critic_coeff),
                                  loss_critic_type=str(t.loss_critic_type), normalize_advantage=bool(t.normalize_advantage))
        gae = GAE(gamma=float(t.gamma), lmbda=float(t.gae_lambda), value_network=critic, average_gae=False)
        params = list(loss_module.parameters())
        optim = torch.optim.Adam(params, lr=float(t.lr), eps=float(t.adam_eps))
        if state is not None:   # the loss, GAE and Adam above draw no random numbers
            frames = ckpt.restore_training(state, actor, critic, optim, env.transform, task)
            print(f"resumed from {resume} at {frames} frames", flush=True)
        task.set_curriculum(stage="broad" if frames >= switch_frame else "narrow")
        buffer = ReplayBuffer(storage=LazyTensorStorage(frames_per_batch), sampler=SamplerWithoutReplacement(),
                              batch_size=minibatch)
        remaining = total_frames - frames
        logger = make_logger(cfg, run_dir)
        stats = EpisodeStats(int(t.trailing_frames), int(cfg.env.shelf.num_locations))
        meta = ckpt.policy_meta(mode, t.hidden, float(t.obs_clip), str(cfg.robot.name))

        def save(path):
            return ckpt.save(path, ckpt.training_payload(actor, critic, optim, env.transform, task, frames, meta,
                                                         OmegaConf.to_container(cfg, resolve=True)))

        if remaining <= 0:
            path = save(last_path)
            env.close()
            return path
        collector = Collector(env, actor, frames_per_batch=frames_per_batch, total_frames=remaining,
                              auto_register_policy_transforms=False)
    except BaseException:
        base.close()
        raise
    stop = StopFlag()
    next_ckpt = (frames // int(t.checkpoint_every_frames) + 1) * int(t.checkpoint_every_frames)
    eval_every = int(t.eval_every_frames)
    next_eval = (frames // eval_every + 1) * eval_every if eval_every > 0 else None
    evaluated_at = None   # frame count of the last evaluation (the final one is skipped if it is this)
    bar = None
    try:
        from tqdm import tqdm

        bar = tqdm(total=total_frames, initial=frames, unit="fr", unit_scale=True, file=sys.stderr, dynamic_ncols=True)
    except ImportError:
        pass
    t_start, frames_start = time.time(), frames
    torch.set_num_threads(int(t.torch_threads))
    t_collect = time.time()   # start of the next batch's collection (bench.mode=train reads perf/collect_s)
    try:
        for i, batch in enumerate(collector):
            t_update = time.time()
            collect_s, collected_broad = t_update - t_collect, task.stage == "broad"
            n_batch = batch.numel()
            frames += n_batch
            stats.add(frames, batch)
            with torch.no_grad():
                gae(batch)
            buffer.empty()
            buffer.extend(batch.reshape(-1))
            diag = collections.defaultdict(list)
            for _ in range(int(t.epochs)):
                for _ in range(frames_per_batch // minibatch):
                    mb = buffer.sample()
                    out = loss_module(mb)
                    loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                    optim.zero_grad()
                    loss.backward()
                    gn = torch.nn.utils.clip_grad_norm_(params, float(t.max_grad_norm))
                    optim.step()
                    for k in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx", "clip_fraction",
                              "explained_variance"):
                        if k in out.keys():
                            diag[k].append(float(out[k].detach().mean()))
                    diag["grad_norm"].append(float(gn))
            collector.update_policy_weights_()
            update_s = time.time() - t_update
            if task.stage == "narrow" and frames >= switch_frame:
                task.set_curriculum(stage="broad")
                print(f"\ncurriculum: broad perturbations from {frames} frames", file=sys.stderr)
            tps = (frames - frames_start) / max(time.time() - t_start, 1e-9)
            scalars = stats.scalars()
            if i % int(t.log_every_batches) == 0:
                for k, v in diag.items():
                    scalars[f"ppo/{k}"] = float(np.mean(v))
                nxt = batch["next"]
                for k in TERMS:
                    scalars[f"reward/{k}"] = float(nxt[f"reward_{k}"].mean())
                scalars["reward/total"] = float(nxt["reward"].mean())
                scalars["perf/transitions_per_s"] = tps
                scalars["perf/update_s"] = update_s
                scalars["perf/collect_s"] = collect_s
                scalars["perf/collected_broad"] = float(collected_broad)
                scalars["curriculum/broad"] = float(task.stage == "broad")
                for k, v in scalars.items():
                    logger.log_scalar(k, v, step=frames)
            if bar is not None:
                bar.update(n_batch)
                bar.set_postfix(tps=f"{tps:.0f}", success=f"{scalars.get('rollout/success_trailing', float('nan')):.3f}")
            if frames >= next_ckpt:
                save(ckpt_dir / f"frames_{frames:09d}.pt")
                save(last_path)
                next_ckpt += int(t.checkpoint_every_frames)
            if next_eval is not None and frames >= next_eval:
                evaluate_policy(cfg, actor, env, logger, frames, run_episodes)
                evaluated_at = frames
                next_eval += eval_every
            if stop.stop:
                break
            t_collect = time.time()
    finally:
        stop.restore()
        if bar is not None:
            bar.close()
        collector.shutdown()
        path = save(last_path)
        env.close()
    if not stop.stop and int(t.eval_n) > 0 and evaluated_at != frames:
        evaluate_policy(cfg, actor, env, logger, frames, run_episodes)
    summary = {"frames": frames, "wall_s": round(time.time() - t_start, 1), "transitions_per_s": round(tps, 1),
               **{k: v for k, v in stats.scalars().items() if k == "rollout/success_trailing"}}
    (run_dir / "train_summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary), file=sys.stderr)
    if str(cfg.logger.backend) == "csv":   # the paper's four panels from this run's logs
        from bookrl.analysis.figures import load_csv_scalars, training_dynamics

        png, _ = training_dynamics(load_csv_scalars(run_dir / "logs"), run_dir)
        print(f"training dynamics: {png}", file=sys.stderr)
    return path


def evaluate_policy(cfg, actor, train_env, logger, frames, run_episodes):
    """Deterministic policy on a small frozen bank, normalised with the current (frozen copy of the) stats."""
    from torchrl.envs import TransformedEnv
    from bookrl import banks
    from bookrl.policy import deterministic, obs_normaliser
    from bookrl.scenario import take

    t = cfg.train
    rows, _ = banks.load(str(t.eval_bank), cfg.env, 7)
    rows = take(rows, slice(0, int(t.eval_n)))
    norm = obs_normaliser(float(t.obs_clip))
    norm.load_state_dict(train_env.transform.state_dict())
    norm[0].freeze()
    env = TransformedEnv(make_env(cfg, num_envs=min(int(t.eval_n), 64)), norm)
    try:
        res = run_episodes(env, deterministic(actor), rows)
    finally:
        env.close()
    rate = float(np.mean([r["success"] for r in res]))
    logger.log_scalar("eval/success", rate, step=frames)
    print(f"\neval at {frames} frames: success {rate:.3f} on {len(res)} conditions of {t.eval_bank}", file=sys.stderr)
    return rate


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
@cli_guard(frozen_bank=False)
def main(cfg: DictConfig) -> None:
    path = train(cfg, hydra_output_dir())
    print(str(path))


if __name__ == "__main__":
    run_main(main)
