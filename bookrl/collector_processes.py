"""The processes behind bookrl.collectors' multiprocess and ray sources: the env factory each collector process
calls, TorchRL's two multi-process collectors as training builds them, and the watchdog over collector processes."""

from __future__ import annotations

import signal
import threading

from bookrl.errors import first_line

ROW_STRIDE = 2**48  # scenario rows per collector: collector j draws rows j * ROW_STRIDE + k of the run's seed
RAY_LOCAL_OBJECT_STORE = 256 * 2**20  # bytes: a batch is a few MB; Ray's default (30 % of RAM) can exceed /dev/shm


class SceneFactory:
    """Builds collector `index`'s env in the collector's own process (picklable: a plain dict of the config).
    Its torch generator (the policy's exploration noise there) is seeded from (seed, index, start row)."""

    def __init__(self, cfg, index: int, num_envs: int, start_row: int, stage: str):
        from omegaconf import OmegaConf

        self.cfg = OmegaConf.to_container(cfg, resolve=True)
        self.index, self.num_envs, self.start_row, self.stage = int(index), int(num_envs), int(start_row), str(stage)

    def __call__(self):
        import numpy as np
        import torch
        from omegaconf import OmegaConf

        from bookrl.factory import make_env

        cfg = OmegaConf.create(self.cfg)
        seed = int(cfg.seed)
        state = np.random.SeedSequence([seed, self.index, self.start_row]).generate_state(2)
        torch.manual_seed(int(state[0]) | (int(state[1]) << 32))
        env = make_env(cfg, num_envs=self.num_envs, contact_metrics=False)
        env.task.stream.counter = self.index * ROW_STRIDE + self.start_row
        env.task.stream.set_curriculum(stage=self.stage)
        return env


class CollectorDied(RuntimeError):
    pass


class CollectorWatchdog:
    """Interrupts this process's main thread when a collector process dies while it waits on the collectors.

    Why by hand: torchrl 0.14.1's weight update waits for every collector's acknowledgement without a timeout
    (SharedMemWeightSyncScheme), so a collector that died during the PPO update left the training process waiting
    for ever at the next update_policy_weights_ (seen in the fault test). A thread polls the processes; while the
    main thread is armed (waiting on a batch or a weight update: RemoteSource._guard) a death sends it SIGUSR1,
    whose handler raises CollectorDied there; while it is not (the PPO update, a checkpoint being written), the
    next arm() raises instead, so nothing is interrupted half-way."""

    SIGNAL = signal.SIGUSR1
    POLL_S = 0.5

    def __init__(self, procs):
        self.procs, self.dead, self.armed = list(procs), None, False
        self.lock, self.stop = threading.Lock(), threading.Event()
        self.main = threading.main_thread().ident
        self.previous = signal.signal(self.SIGNAL, self._raise)
        self.thread = threading.Thread(target=self._watch, name="collector-watchdog", daemon=True)
        self.thread.start()

    def _watch(self) -> None:
        while not self.stop.wait(self.POLL_S):
            gone = [p for p in self.procs if not p.is_alive()]
            if gone:
                with self.lock:
                    self.dead = f"collector process {gone[0].pid} ended with exit code {gone[0].exitcode}"
                    if self.armed:
                        signal.pthread_kill(self.main, self.SIGNAL)
                return

    def _raise(self, signum, frame) -> None:
        if self.armed:  # a signal that arrives after disarm() is left to the next arm()
            raise CollectorDied(self.dead)

    def arm(self) -> None:
        with self.lock:
            if self.dead is not None:
                raise CollectorDied(self.dead)
            self.armed = True

    def disarm(self) -> None:
        with self.lock:
            self.armed = False

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        signal.signal(self.SIGNAL, self.previous)


def described(err: BaseException) -> str:
    """An error from a collector as its type and first line: "CollectorDied: collector process ... ended ..."."""
    line, name = first_line(err), type(err).__name__
    return line if line == name else f"{name}: {line}"


def make_multiprocess(cfg, factories, policy, frames_per_batch: int, total: int):
    from torchrl.collectors import MultiSyncCollector

    return MultiSyncCollector(
        factories,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=total,
        cat_results=0,  # [num_envs, rollout_steps]: each collector's scenes one after the other
        auto_register_policy_transforms=False,
    )


def make_ray(cfg, factories, policy, frames_per_batch: int, total: int):
    from torchrl.collectors import Collector
    from torchrl.collectors.distributed import RayCollector

    collector = RayCollector(
        factories,
        policy=policy,
        frames_per_batch=frames_per_batch,
        total_frames=total,
        collector_class=Collector,
        collector_kwargs={"auto_register_policy_transforms": False},
        num_collectors=len(factories),
        sync=True,
        remote_configs={"num_cpus": float(cfg.train.collector.cpus_per_collector)},
    )
    collector.update_policy_weights_()  # RayCollector's actors start without the policy's weights
    return collector
