"""The one episode runner, and the controller that drives it, over the env's public API only.

    results = run_episodes(env, act, rows)              # every row once; one result dict per row, in row order
    runner = EpisodeRunner(env, act); runner.run(steps=500)   # the seeded stream for 500 steps (benchmarks)

Rows go in through `env.set_scenarios`; each scene's outcome comes out of the step's "next" keys
("condition", "success", "success_paper", "failure_mode", "slot_index", "episode_steps", "metrics"), so a result is
read from what the env declares in its specs, never from its internals. Evaluation, protocols,
rollout videos, benchmarks and tests all run episodes through here; `on_step(td, env)` is called
after the first reset and after every step (with the step's "next" tensordict) for per-step work
such as video frames. A row's outcome depends only on the row (each reset restores a pristine scene),
so which scene runs it does not change results.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch

from bookrl.command_config import EVAL_POLICIES, RELEASE_ACTIONS
from bookrl.control.fusion import ACTION_DIM
from bookrl.errors import BookRLError, positive_int, require
from bookrl.insertion import METRICS
from bookrl.task.success import FAILURE_MODES

# success: the task's verdict; success_paper: the paper's criteria against the original slot (they differ only
# with movable neighbours: bookrl.task.verdict)
RESULT_FIELDS = ("id", "slot", "success", "success_paper", "failure_mode", "steps") + METRICS


def _result(nxt, i: int) -> dict:
    mode = int(nxt["failure_mode"][i, 0])
    return {
        "id": int(nxt["condition"][i, 0]),
        "slot": int(nxt["slot_index"][i, 0]),
        "success": mode == 0,
        "success_paper": bool(nxt["success_paper"][i, 0]),
        "failure_mode": FAILURE_MODES[mode],
        "steps": int(nxt["episode_steps"][i, 0]),
        **{k: float(nxt["metrics", k][i, 0]) for k in METRICS},
    }


class EpisodeRunner:
    """Steps `env` with `act` (td -> td with "action" set), resetting scenes as their episodes end.

    run(rows): every row once, results in row order. run(steps=k): k control steps of the env's own
    scenario stream, continuing where the previous run(steps=...) stopped (benchmarks time a run after
    a warm-up one); returns the episodes that ended.
    """

    def __init__(self, env, act, on_step=None):
        self.env, self.act, self.on_step = env, act, on_step
        self.base = getattr(env, "base_env", env)  # a TransformedEnv (normalised observations) or the env itself
        self.n = int(self.base.batch_size[0])
        self.td = None

    def _start(self, rows):
        self.base.set_scenarios(rows)
        self.td = self.env.reset()
        if self.on_step is not None:
            self.on_step(self.td, self.env)

    def _step(self) -> list[dict]:
        """One control step of every scene; the results of the episodes that ended on it."""
        from torchrl.envs.utils import step_mdp

        with torch.no_grad():
            td = self.act(self.td)
        td = self.env.step(td)
        nxt = td["next"]
        if self.on_step is not None:
            self.on_step(nxt, self.env)
        done = nxt["done"].reshape(self.n).numpy()
        ended = [_result(nxt, i) for i in np.flatnonzero(done)]
        td = step_mdp(td)
        if done.any():
            td["_reset"] = torch.as_tensor(done).reshape(self.n, 1)
            td = self.env.reset(td)
        self.td = td
        return ended

    def run(self, rows: dict | None = None, *, steps: int | None = None, progress: bool = False) -> list[dict]:
        require((rows is None) != (steps is None), "EpisodeRunner.run: give rows or steps, not both")
        if rows is None:
            if self.td is None:
                self._start(None)
            out = []
            for _ in range(int(steps)):
                out += self._step()
            return out
        total = len(rows["index"])
        results: list = [None] * total
        bar = _progress(total) if progress else None
        try:
            self._start(rows)
            done_count = 0
            while done_count < total:
                for r in self._step():
                    if r["id"] >= 0:
                        results[r["id"]] = r
                        done_count += 1
                        if bar is not None:
                            bar.update(1)
        finally:
            self.base.set_scenarios(None)
            self.td = None  # the stream restarts with a reset next time
            if bar is not None:
                bar.close()
        return results


def run_episodes(env, act, rows: dict, *, on_step=None, progress: bool = False) -> list[dict]:
    """Every row of `rows` once on `env`; one result dict per row, in row order (EpisodeRunner.run)."""
    return EpisodeRunner(env, act, on_step).run(rows, progress=progress)


def _progress(total: int):
    from tqdm import tqdm

    return tqdm(total=total, desc="conditions", file=sys.stderr, dynamic_ncols=True)


# ------------------------------------------------------------------ controllers


RELEASE_NOISE_STREAM = 3  # last word of the release noise's seed (eval seed, row seed, row index, 3): not bookrl.scenario's


class ReleaseNoise:
    """eval.release_action=sampled: one standard normal per scene and control step, a function of (seed, the
    scene's scenario row, the episode step) alone, so a bank row keeps its outcome whichever scene runs it and
    whatever runs beside it. Scenes without a row (the seeded stream, idle scenes) get 0: the deterministic action."""

    def __init__(self, seed: int, env):
        self.seed, self.env = int(seed), getattr(env, "base_env", env)
        self.length = int(self.env.task.max_steps) + 1
        self.tables: dict[tuple[int, int], np.ndarray] = {}

    def table(self, row_seed: int, row_index: int) -> np.ndarray:
        key = (row_seed, row_index)
        if key not in self.tables:
            seq = np.random.SeedSequence([self.seed, row_seed, row_index, RELEASE_NOISE_STREAM])
            self.tables[key] = np.random.default_rng(seq).standard_normal(self.length)
        return self.tables[key]

    def __call__(self, td) -> np.ndarray:
        keys = self.env.row_key
        steps = np.minimum(td["episode_steps"].reshape(-1).numpy(), self.length - 1)
        out = np.zeros(len(keys))
        for i in np.flatnonzero(keys[:, 1] >= 0):
            out[i] = self.table(int(keys[i, 0]), int(keys[i, 1]))[steps[i]]
        return out


def controller_actor(cfg, env, data: dict | None = None):
    """(act, transform) for the configured controller and `eval.policy`: act is td -> td with "action"
    set; transform is the checkpoint's frozen observation normaliser to wrap the env with (or None).
    nominal (or eval.policy=zero): zero policy action; random: uniform in [-1, 1] (seeded);
    checkpoint: the trained policy of `checkpoint=PATH`, deterministic (data: that checkpoint, already read and
    checked by checked_policy; None = read it here); with eval.release_action=sampled its release column is
    sampled as in training (ReleaseNoise), the motion columns stay deterministic."""
    mode = str(cfg.controller.mode)
    n = int(env.batch_size[0])
    policy = str(cfg.eval.policy)
    if mode == "nominal" or policy == "zero":
        zeros = torch.zeros(n, ACTION_DIM)
        return (lambda td: td.set("action", zeros.clone())), None
    if policy == "random":
        gen = torch.Generator().manual_seed(int(cfg.seed))
        return (lambda td: td.set("action", torch.rand(n, ACTION_DIM, generator=gen) * 2 - 1)), None
    require(policy == "checkpoint", f"eval.policy '{policy}' unknown; allowed: {', '.join(EVAL_POLICIES)}")
    require(
        cfg.checkpoint is not None,
        f"controller '{mode}' needs checkpoint=PATH (or eval.policy=zero|random for an untrained policy)",
    )
    from bookrl.checkpoint import checked_policy, policy_from

    release = str(cfg.eval.release_action)
    require(release in RELEASE_ACTIONS, f"eval.release_action '{release}' unknown; allowed: {', '.join(RELEASE_ACTIONS)}")
    noise = ReleaseNoise(int(cfg.seed), env) if release == "sampled" else None
    return policy_from(data if data is not None else checked_policy(str(cfg.checkpoint), cfg), env, release_noise=noise)


def policy_checkpoint(cfg) -> dict | None:
    """The checkpoint controller_actor restores, read and checked (controller, sizes, env.observation.book_pose);
    None where the controller loads none (or controller_actor reports a missing one in its own line). A checkpoint
    given where none is loaded (the nominal, or eval.policy=zero|random) is an error, not silently left unused."""
    mode, policy = str(cfg.controller.mode), str(cfg.eval.policy)
    if cfg.checkpoint is not None and (mode == "nominal" or policy != "checkpoint"):
        what = f"controller '{mode}'" if mode == "nominal" else f"eval.policy={policy}"
        raise BookRLError(
            f"checkpoint={cfg.checkpoint} given, but {what} loads no policy; use +experiment=residual (or ppo_only) "
            "with eval.policy=checkpoint to evaluate it, or drop checkpoint="
        )
    if mode == "nominal" or policy != "checkpoint" or cfg.checkpoint is None:
        return None
    from bookrl.checkpoint import checked_policy

    return checked_policy(str(cfg.checkpoint), cfg)


def run_controller(
    cfg,
    rows: dict,
    num_envs: int,
    mode: str | None = None,
    progress: bool = False,
    on_step=None,
    data=None,
    pools=None,
    wrap_act=None,
) -> list[dict]:
    """Build the env for `cfg` (controller `mode`, default cfg.controller.mode), its controller (and
    the checkpoint's normaliser), run every row once, close. data: policy_checkpoint(cfg) if already read;
    pools: a bookrl.sim.pool_cache.ScenePools whose scenes the env runs on (kept open for the next run);
    wrap_act(act, env) -> act: a controller that sees each step's action before the env does (traces)."""
    from torchrl.envs import TransformedEnv

    from bookrl.factory import make_env

    if data is None:
        data = policy_checkpoint(cfg)  # read once; a wrong checkpoint fails before any scene is built
    env = make_env(cfg, num_envs=num_envs, mode=mode, pools=pools)
    try:
        act, transform = controller_actor(cfg, env, data)
        if wrap_act is not None:
            act = wrap_act(act, env)
        run_env = TransformedEnv(env, transform) if transform is not None else env
        return run_episodes(run_env, act, rows, progress=progress, on_step=on_step)
    finally:
        env.close()


def run_config(cfg, controller: str, checkpoint):
    """A copy of cfg that runs `controller` with `checkpoint` (its trained policy when one is given)."""
    from omegaconf import open_dict

    run_cfg = cfg.copy()
    with open_dict(run_cfg):
        run_cfg.controller.mode = controller
        run_cfg.checkpoint = checkpoint
        if checkpoint is not None:
            run_cfg.eval.policy = "checkpoint"
    return run_cfg


def evaluate_rows(cfg, controller: str, checkpoint, rows: dict, progress: bool = False, pools=None) -> tuple[list[dict], float]:
    """One episode per row for one controller (and checkpoint); returns (results, wall seconds, the scene
    build included unless `pools` (bookrl.sim.pool_cache.ScenePools) already holds the pool)."""
    run_cfg = run_config(cfg, controller, checkpoint)
    num_envs = min(positive_int(cfg.env.num_envs, "env.num_envs"), len(rows["index"]))
    t0 = time.time()
    results = run_controller(run_cfg, rows, num_envs, mode=controller, progress=progress, pools=pools)
    return results, time.time() - t0
