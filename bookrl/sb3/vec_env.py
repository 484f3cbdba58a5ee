"""An SB3 VecEnv over one batched InsertionTask: N scenes of one scene pool stepped together, numpy in and out.

    venv = InsertionVecEnv(make_task(cfg, num_envs=train.num_envs, contact_metrics=False))   # as TorchRL training builds it
    obs = venv.reset(); obs, reward, done, infos = venv.step(actions)
    episodes = venv.drain_episodes(); rewards = venv.drain_rewards()   # what a batch finished / earned

SB3's own vectorisers (DummyVecEnv, SubprocVecEnv) step N separate envs; the task is already batched (one IK call,
one pool of worker processes for all scenes), so this class adapts it to the VecEnv interface instead. Ended scenes
are reset in the same step, as SB3 expects: their last observation is infos[i]["terminal_observation"] and
infos[i]["TimeLimit.truncated"] says the episode hit its time limit without terminating (SB3 then bootstraps it).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from bookrl.gym_env import ACTION_SPACE, OBSERVATION_SPACE
from bookrl.task.reward import TERMS


class InsertionVecEnv(VecEnv):
    """train.num_envs scenes of one bookrl.insertion.InsertionTask as an SB3 VecEnv (the caller owns the task;
    close() closes it). The finished episodes (success, failure mode, slot, length) and the reward terms of the steps
    since the last drain are kept for the run's logs (bookrl.run_monitor.EpisodeStats, reward/*)."""

    def __init__(self, task):
        self.task = task
        self.render_mode = None  # read by VecEnv.__init__ through get_attr
        super().__init__(task.n, OBSERVATION_SPACE, ACTION_SPACE)
        self._actions = None
        self._episodes: list[tuple[np.ndarray, ...]] = []
        self._reward_sums: dict[str, float] = defaultdict(float)
        self._transitions = 0

    # ------------------------------------------------------------------ VecEnv
    def reset(self) -> np.ndarray:
        """Every scene to a new condition of the task's scenario stream. The stream is seeded by the config's seed
        when the task is built (as for TorchRL training); SB3's per-env seeds (VecEnv.seed) do not reseed it."""
        self._reset_seeds()
        self._reset_options()
        return self.task.reset(None, None).astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, terms, terminated, truncated, info = self.task.step(self._actions)
        obs = obs.astype(np.float32)
        self._count(reward, terms)
        ended = np.asarray(terminated, bool) | np.asarray(truncated, bool)
        infos = [{} for _ in range(self.num_envs)]
        if ended.any():
            idx = np.flatnonzero(ended)
            self._episodes.append(
                (
                    np.asarray(info["success"], bool)[idx],
                    np.asarray(info["failure_mode"], np.int64)[idx],
                    self.task.slot_index[idx].copy(),  # the ended episode's slot: read before the reset below
                    np.asarray(info["steps"], np.int64)[idx],
                )
            )
            for i in idx:  # SB3 bootstraps the value of an episode cut by its time limit, not of a terminated one
                infos[i] = {
                    "terminal_observation": obs[i].copy(),
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                }
            obs = self.task.reset(ended, None).astype(np.float32)
        return obs, np.asarray(reward, np.float32), ended, infos

    def close(self) -> None:
        if self.task is not None:
            self.task.close()
            self.task = None

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    # ------------------------------------------------------------------ the run's logs
    def _count(self, reward: np.ndarray, terms: dict) -> None:
        for k in TERMS:
            self._reward_sums[k] += float(np.sum(terms[k]))
        self._reward_sums["total"] += float(np.sum(reward))
        self._transitions += len(reward)

    def drain_episodes(self) -> tuple[np.ndarray, ...]:
        """(success, failure-mode index, slot, steps) of the episodes finished since the last drain, in order."""
        parts = self._episodes or [(np.zeros(0, bool), *(np.zeros(0, np.int64) for _ in range(3)))]
        self._episodes = []
        return tuple(np.concatenate(column) for column in zip(*parts))

    def drain_rewards(self) -> dict:
        """Mean per transition of every reward term ("total": the reward) since the last drain."""
        n = max(self._transitions, 1)
        means = {k: v / n for k, v in self._reward_sums.items()}
        self._reward_sums, self._transitions = defaultdict(float), 0
        return means
