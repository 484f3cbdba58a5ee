"""TorchRL environment: a batched EnvBase (batch_size [N]) over `InsertionTask`.

All N scenes step at once; partial resets come through `_reset` with a "_reset" mask. Besides the
observation, every step carries the episode bookkeeping a trainer or evaluator needs (success,
failure mode, shelf location, each reward term), declared in the specs like any other key.
"""
from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from bookrl.control.fusion import ACTION_DIM
from bookrl.insertion import InsertionTask
from bookrl.task.observation import OBS_DIM
from bookrl.task.reward import TERMS
from bookrl.task.success import FAILURE_MODES

INFO_FLOAT = ("phase", "lead_depth")


class BookInsertionEnv(EnvBase):
    def __init__(self, task: InsertionTask, device="cpu"):
        n = task.n
        super().__init__(batch_size=torch.Size([n]), device=device)
        self.task = task
        self.row_source = None   # callable k -> scenario rows (frozen banks); None = sample from the seed
        self.last_rows = None
        f32 = torch.float32
        obs = {"observation": Unbounded(shape=(n, OBS_DIM), dtype=f32),
               "success": Categorical(2, shape=(n, 1), dtype=torch.bool),
               "failure_mode": Categorical(len(FAILURE_MODES), shape=(n, 1), dtype=torch.int64),
               "slot_index": Categorical(int(task.cfg.shelf.num_locations), shape=(n, 1), dtype=torch.int64),
               "episode_steps": Unbounded(shape=(n, 1), dtype=torch.int64),
               "nominal_action": Unbounded(shape=(n, ACTION_DIM), dtype=f32)}
        for k in INFO_FLOAT:
            obs[k] = Unbounded(shape=(n, 1), dtype=f32)
        for k in TERMS:
            obs[f"reward_{k}"] = Unbounded(shape=(n, 1), dtype=f32)
        self.observation_spec = Composite(obs, shape=(n,))
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(n, ACTION_DIM), dtype=f32)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=f32)
        self.done_spec = Composite(
            done=Categorical(2, shape=(n, 1), dtype=torch.bool),
            terminated=Categorical(2, shape=(n, 1), dtype=torch.bool),
            truncated=Categorical(2, shape=(n, 1), dtype=torch.bool),
            shape=(n,),
        )

    # TorchRL hooks -----------------------------------------------------------
    def _set_seed(self, seed):
        if seed is not None:
            self.task.seed = int(seed)
            self.task.sample_counter = 0

    def _td(self, obs, terms=None, info=None):
        n = self.task.n
        # torch.tensor copies: as_tensor would share memory with the task's arrays (steps, slot_index),
        # which the next reset overwrites while collected batches still hold them.
        t = lambda x, dt=torch.float32: torch.tensor(np.asarray(x), dtype=dt).reshape(n, -1)  # noqa: E731
        out = {
            "observation": t(obs),
            "slot_index": t(self.task.slot_index, torch.int64),
            "episode_steps": t(self.task.steps, torch.int64),
            "phase": t(self.task.phase),
            "lead_depth": t(self.task.task.lead_depth),
            "nominal_action": t(self.task.nominal()),
            "success": t(info["success"] if info else np.zeros(n, bool), torch.bool),
            "failure_mode": t(info["mode"] if info else np.zeros(n, np.int64), torch.int64),
        }
        for k in TERMS:
            out[f"reward_{k}"] = t(terms[k] if terms else np.zeros(n))
        return out

    def _reset(self, tensordict=None, **kwargs):
        n = self.task.n
        mask = np.ones(n, bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(n).cpu().numpy().astype(bool)
        rows = self.row_source(int(mask.sum())) if (self.row_source is not None and mask.any()) else None
        self.last_rows = rows
        obs = self.task.reset(mask, rows)
        out = self._td(obs)
        false = torch.zeros(n, 1, dtype=torch.bool)
        out.update(done=false, terminated=false.clone(), truncated=false.clone())
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict):
        # InsertionTask.step checks the action (shape, dtype, reset first), tensor or array alike
        obs, reward, terms, terminated, truncated, info = self.task.step(tensordict["action"])
        out = self._td(obs, terms, info)
        n = self.task.n
        out["reward"] = torch.as_tensor(reward, dtype=torch.float32).reshape(n, 1)
        term = torch.as_tensor(terminated).reshape(n, 1)
        trunc = torch.as_tensor(truncated).reshape(n, 1)
        out.update(done=term | trunc, terminated=term, truncated=trunc)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def render(self, i: int = 0, **kwargs) -> np.ndarray:
        """RGB array (H, W, 3) of scene i from the shelf-side camera."""
        return self.task.render(i, **kwargs)

    def close(self, *, raise_if_closed: bool = True):
        try:
            self.task.close()
        finally:
            super().close(raise_if_closed=raise_if_closed)
