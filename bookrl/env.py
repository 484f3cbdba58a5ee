"""TorchRL environment: a batched EnvBase (batch_size [N]) over `InsertionTask`.

All N scenes step at once; partial resets come through `_reset` with a "_reset" mask.

Inputs: "action" (N, 6) in [-1, 1]. Scenario rows: sampled from the env's seeded stream, or, after
`set_scenarios(rows)`, taken in order from those rows (frozen banks), one per reset scene.
Outputs, every step, all declared in the specs: "observation" (N, 12); the episode bookkeeping a
trainer or evaluator needs: "success" (the task's verdict) and "success_paper" (the paper's criteria against
the original slot; the same with fixed neighbours, bookrl.task.verdict), "failure_mode" (index into
bookrl.task.success.FAILURE_MODES), "slot_index", "episode_steps", "phase", "condition" (position of the
scene's row in the rows given to `set_scenarios`; -1 for a sampled row or a scene kept busy after the last
row); each reward term ("reward_<term>"); and "metrics" (float64), the episode's numbers so far (at a done
step: its final numbers): the true-slot-frame errors, release depth, what the movable neighbours went
through, the lateral margins and contact maxima (bookrl.insertion.METRICS).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from bookrl.control.fusion import ACTION_DIM
from bookrl.insertion import METRICS, InsertionTask
from bookrl.scenario import take
from bookrl.task.observation import OBS_DIM
from bookrl.task.reward import TERMS
from bookrl.task.success import FAILURE_MODES


class BookInsertionEnv(EnvBase):
    def __init__(self, task: InsertionTask, device="cpu"):
        n = task.n
        super().__init__(batch_size=torch.Size([n]), device=device)
        self.task = task
        self._rows, self._cursor = None, 0  # set_scenarios
        self.condition = np.full(n, -1, dtype=np.int64)
        self.row_key = np.full((n, 2), -1, dtype=np.int64)  # (seed, index) of each scene's scenario row; -1: none
        f32 = torch.float32
        obs = {
            "observation": Unbounded(shape=(n, OBS_DIM), dtype=f32),
            "success": Categorical(2, shape=(n, 1), dtype=torch.bool),
            "success_paper": Categorical(2, shape=(n, 1), dtype=torch.bool),
            "failure_mode": Categorical(len(FAILURE_MODES), shape=(n, 1), dtype=torch.int64),
            "slot_index": Categorical(int(task.cfg.shelf.num_locations), shape=(n, 1), dtype=torch.int64),
            "episode_steps": Unbounded(shape=(n, 1), dtype=torch.int64),
            "phase": Unbounded(shape=(n, 1), dtype=f32),
            "condition": Unbounded(shape=(n, 1), dtype=torch.int64),
            "metrics": Composite({k: Unbounded(shape=(n, 1), dtype=torch.float64) for k in METRICS}, shape=(n,)),
        }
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

    def set_scenarios(self, rows: dict | None) -> None:
        """Run these scenario rows (a batch dict, bookrl.scenario) from the next reset on: each reset
        scene takes the next row; past the last, scenes rerun row 0 with condition -1 (keeps the
        batch full; ignore their outcomes) and are idle: their physics is not stepped. None: back to the
        seeded stream, every scene stepped."""
        self._rows, self._cursor = rows, 0
        if rows is None:
            self.task.set_idle(None)

    def _next_rows(self, k: int):
        total = len(self._rows["index"])
        pos = np.arange(self._cursor, self._cursor + k)
        self._cursor += k
        valid = pos < total
        return take(self._rows, np.where(valid, pos, 0)), np.where(valid, pos, -1)

    # TorchRL hooks -----------------------------------------------------------
    def _set_seed(self, seed):
        if seed is not None:
            self.task.stream.reseed(seed)

    def _td(self, obs, terms=None, info=None):
        n, task = self.task.n, self.task
        # torch.tensor copies: as_tensor would share memory with the task's arrays (steps, slot_index),
        # which the next reset overwrites while collected batches still hold them.
        t = lambda x, dt=torch.float32: torch.tensor(np.asarray(x), dtype=dt).reshape(n, -1)  # noqa: E731
        out = {
            "observation": t(obs),
            "slot_index": t(task.slot_index, torch.int64),
            "episode_steps": t(task.episode_steps(), torch.int64),
            "phase": t(task.phase),
            "condition": t(self.condition, torch.int64),
            "success": t(info["success"] if info else np.zeros(n, bool), torch.bool),
            "success_paper": t(info["success_paper"] if info else np.zeros(n, bool), torch.bool),
            "failure_mode": t(info["failure_mode"] if info else np.zeros(n, np.int64), torch.int64),
            "metrics": TensorDict({k: t(v, torch.float64) for k, v in task.metrics().items()}, batch_size=[n]),
        }
        for k in TERMS:
            out[f"reward_{k}"] = t(terms[k] if terms else np.zeros(n))
        return out

    def _reset(self, tensordict=None, **kwargs):
        n = self.task.n
        mask = np.ones(n, bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(n).cpu().numpy().astype(bool)
        rows = None
        if mask.any():
            if self._rows is not None:
                rows, self.condition[mask] = self._next_rows(int(mask.sum()))
                self.task.set_idle(self.condition < 0)
                key = np.stack([rows["seed"], rows["index"]], axis=1).astype(np.int64)
                self.row_key[mask] = np.where(self.condition[mask, None] >= 0, key, -1)
            else:
                self.condition[mask] = -1
                self.row_key[mask] = -1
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
        """RGB array (H, W, 3) of scene i from the shelf-side camera (aimed at its slot by default)."""
        return self.task.render(i, **kwargs)

    def close(self, *, raise_if_closed: bool = True):
        try:
            self.task.close()
        finally:
            super().close(raise_if_closed=raise_if_closed)
