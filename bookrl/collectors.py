"""Where training's transitions come from (train.collector): one TorchRL collector in this process, or several
collector processes, each owning its own scene pool and batched IK.

    source = make_source(cfg, sizes)      # LocalSource (backend=local) | RemoteSource (multiprocess | ray)
    actor = make_actor(source.action_spec, ...); source.prepare()
    source.start(actor, frames_left, frames)
    for batch in source.batches():        # [train.num_envs, train.rollout_steps], observations normalised
        ppo_update(...); source.after_update(); source.set_stage(...)
    source.close()

- local: TorchRL's Collector over one batched env whose observations the running statistics (RunningObsNorm)
  normalise as they are collected, step by step.
- multiprocess: TorchRL's MultiSyncCollector; ray: TorchRL's RayCollector on a local Ray cluster started for the
  run, or the one at train.collector.ray_address. Collector j builds train.num_envs / num_collectors scenes (with
  env.num_workers scene workers of its own) and draws the scenario rows (seed, j * 2**48 + start + k): the seed's
  streams, disjoint between collectors and between a run's chunks. The statistics live in this process and
  travel with the policy's weights: the collectors normalise with those of the last update (a frozen affine map
  at the front of the policy), and each batch's observations update them once it is in (SB3's VecNormalize
  updates per step; the difference is one batch of lag). A run from scratch spends its first batch on the
  statistics (collected by the untrained policy, not trained on), since the untrained policy has none to use.
  PPO stays synchronous: every update trains on one batch of train.frames_per_batch transitions collected with
  the weights of the update before, and the collectors get the new weights before they collect again.
  The curriculum switch restarts the collectors on the broad stage (once per run).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys

from bookrl.collector_processes import (
    RAY_LOCAL_OBJECT_STORE,
    CollectorWatchdog,
    SceneFactory,
    described,
    make_multiprocess,
    make_ray,
)
from bookrl.errors import BookRLError

COLLECTOR_BACKENDS = ("local", "multiprocess", "ray")  # train.collector.backend


def check_collector(t) -> None:
    """train.collector's values against the run's sizes and learner, in one line each (config_schema runs it)."""
    c = t["collector"]
    backend, k = c["backend"], c["num_collectors"]
    if backend == "local" and k != 1:
        raise BookRLError(
            f"train.collector.num_collectors={k} needs collector processes: "
            "train.collector.backend=multiprocess or ray (local is one collector in this process)"
        )
    if t["num_envs"] % k:
        raise BookRLError(
            f"train.num_envs={t['num_envs']} must be a multiple of train.collector.num_collectors={k} "
            "(each collector owns an equal share of the scenes)"
        )
    if backend != "local" and t.get("learner", "torchrl") != "torchrl":
        raise BookRLError(
            f"train.collector.backend={backend} is the torchrl learner's; train.learner={t['learner']} collects "
            "with its own VecEnv in this process (train.collector.backend=local)"
        )


def make_source(cfg, sizes):
    """The collection source train.collector.backend names."""
    backend = str(cfg.train.collector.backend)
    return LocalSource(cfg, sizes) if backend == "local" else RemoteSource(cfg, sizes, backend)


class LocalSource:
    """One TorchRL Collector on a batched env in this process, observations normalised by the env's transform."""

    def __init__(self, cfg, sizes):
        from torchrl.envs import TransformedEnv

        from bookrl.factory import make_env
        from bookrl.policy import obs_normaliser, stats_dtype

        self.sizes = sizes
        # The collector does not pay for contact-fidelity metrics (a contact query per substep, ~7 % of a
        # physics step); the periodic evaluation measures them.
        base = make_env(cfg, num_envs=sizes.num_envs, contact_metrics=False)
        norm = obs_normaliser(float(cfg.train.obs_clip), stats_dtype(cfg.train.obs_stats_dtype))
        self.env = TransformedEnv(base, norm)
        self.collector = None

    @property
    def action_spec(self):
        return self.env.action_spec

    @property
    def obs_norm(self):
        return self.env.transform

    @property
    def stream(self):
        return self.env.base_env.task.stream

    def prepare(self) -> None:
        self.env.reset()  # initialises the normaliser's statistics shapes

    def start(self, actor, remaining: int, frames: int) -> None:
        from torchrl.collectors import Collector

        self.collector = Collector(
            self.env,
            actor,
            frames_per_batch=self.sizes.frames_per_batch,
            total_frames=remaining,
            auto_register_policy_transforms=False,
        )

    def batches(self):
        yield from self.collector

    def after_update(self) -> None:
        self.collector.update_policy_weights_()

    def set_stage(self, stage: str, frames: int) -> None:
        self.stream.set_curriculum(stage=stage)

    def close(self) -> None:
        if self.collector is not None:
            self.collector.shutdown()
        self.env.close()


@dataclasses.dataclass
class RemoteStream:
    """What a checkpoint records of a remote run's scenario streams: the stage, and the row the collectors start
    from when they are (re)built (a function of the frame count; bookrl.checkpoint stores it as sample_counter)."""

    stage: str
    counter: int = 0


class RemoteSource:
    """num_collectors TorchRL collector processes (MultiSyncCollector, or RayCollector's actors)."""

    def __init__(self, cfg, sizes, backend: str):
        import torch
        from torchrl.data import Bounded

        from bookrl.control.fusion import ACTION_DIM
        from bookrl.policy import obs_normaliser, stats_dtype

        self.cfg, self.sizes, self.backend = cfg, sizes, backend
        self.num_collectors = int(cfg.train.collector.num_collectors)
        self.action_spec = Bounded(-1.0, 1.0, shape=(sizes.num_envs, ACTION_DIM), dtype=torch.float32)
        # the statistics (checkpointed as local's)
        self.obs_norm = obs_normaliser(float(cfg.train.obs_clip), stats_dtype(cfg.train.obs_stats_dtype))
        self.stream = RemoteStream(stage=str(cfg.env.curriculum_stage))
        self.collector = self.policy = self.front = self.watchdog = None
        self.warmup = self.ray_owned = False
        self._rebuild = None  # the frame count at which set_stage asked for new collectors

    def prepare(self) -> None:
        pass

    def start(self, actor, remaining: int, frames: int) -> None:
        from tensordict.nn import TensorDictModule, TensorDictSequential

        from bookrl.policy import OBS_KEY, AffineObsNorm

        # in the statistics' dtype: the configured one, or a resumed run's own
        self.front = AffineObsNorm(float(self.cfg.train.obs_clip), dtype=self.obs_norm[0].dtype_in_use)
        self.warmup = self.obs_norm[0]._loc is None  # a run from scratch: no statistics yet
        if not self.warmup:
            self.front.set_from(self.obs_norm[0])
        self.policy = TensorDictSequential(TensorDictModule(self.front, in_keys=[OBS_KEY], out_keys=[OBS_KEY]), actor)
        extra = self.sizes.frames_per_batch if self.warmup else 0
        if self.backend == "ray":
            self._connect_ray()
        self._build(remaining + extra, frames)

    def _connect_ray(self) -> None:
        """Ray for this run: the cluster at train.collector.ray_address, or a local one that close() shuts down (it
        outlives the collectors of the curriculum restart; RayCollector leaves a cluster it did not start running)."""
        import ray

        c = self.cfg.train.collector
        address = c.ray_address
        if address is None:
            # at least the CPUs the collectors request: Ray would otherwise wait for ever to place the last ones
            cpus = max(os.cpu_count() or 1, math.ceil(int(c.num_collectors) * float(c.cpus_per_collector)))
            init = {"num_cpus": cpus, "include_dashboard": False, "object_store_memory": RAY_LOCAL_OBJECT_STORE}
        else:
            init = {"address": str(address)}
        if not ray.is_initialized():
            try:
                ray.init(**init, log_to_driver=False)
            except Exception as err:
                raise BookRLError(f"train.collector.ray_address={address}: Ray did not start: {described(err)}") from None
            self.ray_owned = True

    def _build(self, total: int, frames: int) -> None:
        """The collectors, drawing rows from frames + num_envs on (more than the rows drawn before: a row is an
        episode of at least one transition, plus each scene's first)."""
        per = self.sizes.num_envs // self.num_collectors
        start = frames + self.sizes.num_envs
        self.stream.counter = start
        factories = [SceneFactory(self.cfg, j, per, start, self.stream.stage) for j in range(self.num_collectors)]
        self.total = total
        try:
            self.collector = (make_multiprocess if self.backend == "multiprocess" else make_ray)(
                self.cfg, factories, self.policy, self.sizes.frames_per_batch, total
            )
        except Exception as err:  # a collector that could not start (a bad ray_address, a crash while building)
            raise BookRLError(f"train.collector.backend={self.backend}: the collectors did not start: {described(err)}") from None
        if self.backend == "multiprocess":
            self.watchdog = CollectorWatchdog(self.collector.procs)

    def batches(self):
        """[num_envs, rollout_steps] batches: the observations as the policy saw them, the next observations
        normalised by the same statistics; the statistics updated with each batch's next observations."""
        from bookrl.policy import OBS_KEY

        while self.total > 0:
            it = iter(self.collector)
            while True:
                with self._guard():
                    batch = next(it, None)
                if batch is None:
                    return
                batch = batch.reshape(-1, batch.shape[-1])  # ray stacks its collectors' batches
                raw = batch["next", OBS_KEY]
                batch["next", OBS_KEY] = self.front(raw)
                self._update_stats(raw)
                self.total -= batch.numel()
                if self.warmup:  # the first batch of a run from scratch: statistics only
                    self.warmup = False
                    print(
                        f"observation statistics initialised from a first batch of {batch.numel()} transitions (not trained on)",
                        file=sys.stderr,
                        flush=True,
                    )
                    self.after_update()
                    continue
                yield batch
                if self._rebuild is not None:
                    break
            frames, self._rebuild = self._rebuild, None
            self._shutdown_collectors()
            if self.total > 0:
                self._build(self.total, frames)

    @contextlib.contextmanager
    def _guard(self):
        """Waiting on the collectors: a collector that dies (or any error of theirs) becomes one line."""
        try:
            if self.watchdog is not None:
                self.watchdog.arm()
            yield
        except BookRLError:
            raise
        except Exception as err:
            raise BookRLError(
                f"train.collector.backend={self.backend}: a collector failed ({described(err)}); the last "
                "checkpoint is intact: run the same command again to resume from it"
            ) from None
        finally:
            if self.watchdog is not None:
                self.watchdog.disarm()

    def _update_stats(self, raw) -> None:
        from tensordict import TensorDict

        from bookrl.policy import OBS_KEY

        flat = TensorDict({OBS_KEY: raw.reshape(-1, raw.shape[-1])}, batch_size=[raw.shape[:-1].numel()])
        self.obs_norm[0]._step(flat, flat.clone())  # the library's running update (the returned copy unused)
        self.front.set_from(self.obs_norm[0])

    def after_update(self) -> None:
        with self._guard():
            self.collector.update_policy_weights_()

    def set_stage(self, stage: str, frames: int) -> None:
        if stage != self.stream.stage:
            self.stream.stage = str(stage)
            if self.collector is not None:
                self._rebuild = int(frames)

    def _shutdown_collectors(self) -> None:
        if self.watchdog is not None:
            watchdog, self.watchdog = self.watchdog, None
            watchdog.close()
        if self.collector is not None:
            collector, self.collector = self.collector, None
            collector.shutdown()

    def close(self) -> None:
        try:
            self._shutdown_collectors()
        finally:
            if self.ray_owned:
                import ray

                ray.shutdown()
                self.ray_owned = False
