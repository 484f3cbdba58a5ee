"""Gymnasium interface over the batched task: `gymnasium.make("bookrl/BookInsertion-v0")` (one scene) and
`gymnasium.make_vec("bookrl/BookInsertion-v0", num_envs=N)` (one InsertionTask of N scenes, one scene pool).

`import bookrl` registers the id (bookrl/__init__.py) without importing this module (PyBullet, torch load at make).
Keyword arguments of both: `overrides` (any Hydra override, composed with bookrl.config.compose_config and validated
as the commands validate them: bookrl.config_schema.validate; a bad one raises bookrl's one-line BookRLError), and
the conveniences `experiment` (conf/experiment, default "residual"), `robot`, `clearance_mm`, `bank` (a frozen bank,
bookrl.banks: resets take its rows in order, wrapping around), `seed` (the config's seed) and `num_workers`
(env.num_workers: 0 = in-process scenes, the single env's default). An explicit override wins over a convenience.

Observation Box(-inf, inf, (12,), float32) (bookrl.task.observation), action Box(-1, 1, (6,), float32)
(bookrl.control.fusion). `reset(seed=s)` reseeds the scenario stream (row i of the stream is (s, i)) and rewinds
the bank: the same seed gives the same first observation. At an episode's end info carries its outcome: success,
success_paper, failure_mode (a name of bookrl.task.success.FAILURE_MODES), episode_steps and metrics
(bookrl.insertion.METRICS). The vector env resets ended scenes in the same step (autoreset_mode SAME_STEP, as
the batched task resets a mask of scenes): their last observation and outcome are in infos["final_obs"] /
infos["final_info"] (masks "_final_obs" / "_final_info"), the returned observation is the new episode's first.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from bookrl.config import CONF_DIR, compose_config
from bookrl.control.fusion import ACTION_DIM
from bookrl.errors import BookRLError, first_line, require
from bookrl.task.observation import OBS_DIM
from bookrl.task.success import FAILURE_MODES

OBSERVATION_SPACE = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
ACTION_SPACE = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)


def _key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def gym_overrides(overrides=(), *, experiment="residual", robot=None, clearance_mm=None, bank=None, seed=None, num_workers=0):
    """The Hydra overrides of the keyword arguments: the conveniences first, each only where `overrides` does not
    set its key (an explicit override wins), then `overrides` as given."""
    overrides = [str(o) for o in (overrides or ())]
    require(all("=" in o for o in overrides), f"overrides must be key=value strings; got {overrides}")
    given = {_key(o) for o in overrides}
    conveniences = {
        "experiment": None if experiment is None else f"+experiment={experiment}",
        "robot": None if robot is None else f"robot={robot}",
        "env.clearance_mm": None if clearance_mm is None else f"env.clearance_mm={float(clearance_mm)}",
        "eval.bank": None if bank is None else f"eval.bank={bank}",
        "seed": None if seed is None else f"seed={int(seed)}",
        "env.num_workers": None if num_workers is None else f"env.num_workers={int(num_workers)}",
    }
    return [v for k, v in conveniences.items() if v is not None and k not in given] + overrides


def _check_groups(overrides) -> None:
    """A config-group choice that does not exist (robot=ur5): one line with the allowed ones, as the commands say it."""
    for o in overrides:
        group, value = _key(o), o.split("=", 1)[1]
        if "." not in group and (CONF_DIR / group).is_dir():
            allowed = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
            require(value in allowed, f"unknown {group} '{value}'; allowed: {', '.join(allowed)}")


def gym_config(num_envs: int, overrides=(), **kwargs):
    """(config, bank name or None): composed from conf/ and validated as the commands do (one-line BookRLError)."""
    from bookrl.config_schema import validate

    num_envs = int(num_envs)
    require(num_envs > 0, f"num_envs={num_envs} not allowed; must be a positive integer")
    args = [o for o in gym_overrides(overrides, **kwargs) if _key(o) != "env.num_envs"] + [f"env.num_envs={num_envs}"]
    bank = kwargs.get("bank")
    bank = None if bank in (None, "sampled") else str(bank)  # "sampled": the seeded stream, as without a bank
    _check_groups(args)
    try:
        cfg = compose_config(args)
    except BookRLError:
        raise
    except Exception as err:  # noqa: BLE001  (Hydra / OmegaConf composition errors -> one line)
        raise BookRLError(f"cannot compose the config: {first_line(err)}") from None
    validate(cfg, explicit={_key(o) for o in args}, frozen_bank=bank is not None)
    return cfg, bank


class _Episodes:
    """One InsertionTask of N scenes and what resets it: the seeded scenario stream, or a frozen bank's rows in
    order (wrapping around)."""

    def __init__(self, num_envs: int, overrides=(), **kwargs):
        from bookrl.factory import make_task

        self.cfg, bank = gym_config(num_envs, overrides, **kwargs)
        self.bank_rows, self.cursor = None, 0
        if bank is not None:
            from bookrl import banks
            from bookrl.robot import robot_from_cfg

            self.bank_rows, _ = banks.load(str(bank), self.cfg.env, robot_from_cfg(self.cfg.robot).dof)
        self.task = make_task(self.cfg)
        self.n = self.task.n

    def reset(self, mask=None, seed=None) -> np.ndarray:
        if seed is not None:
            self.task.stream.reseed(int(seed))
            self.cursor = 0
        mask = np.ones(self.n, bool) if mask is None else np.asarray(mask, bool).reshape(self.n)
        rows = None
        if self.bank_rows is not None and mask.any():
            from bookrl.scenario import take

            total = len(self.bank_rows["index"])
            rows = take(self.bank_rows, np.arange(self.cursor, self.cursor + int(mask.sum())) % total)
            self.cursor += int(mask.sum())
        return self.task.reset(mask, rows).astype(np.float32)

    def step(self, action: np.ndarray):
        obs, reward, _, terminated, truncated, info = self.task.step(np.asarray(action, dtype=np.float64))
        return obs.astype(np.float32), reward.astype(np.float64), terminated.astype(bool), truncated.astype(bool), info

    def outcome(self, info: dict, i: int) -> dict:
        """Scene i's episode outcome (at its end)."""
        metrics = {k: float(v[i]) for k, v in self.task.metrics().items()}
        return {
            "success": bool(info["success"][i]),
            "success_paper": bool(info["success_paper"][i]),
            "failure_mode": FAILURE_MODES[int(info["failure_mode"][i])],
            "episode_steps": int(info["steps"][i]),
            "metrics": metrics,
        }

    def close(self) -> None:
        if self.task is not None:
            self.task.close()
            self.task = None


def _seed_of(seed):
    """One seed for the one scenario stream (a list of seeds: its first)."""
    if isinstance(seed, (list, tuple)):
        return None if not seed or seed[0] is None else int(seed[0])
    return None if seed is None else int(seed)


class BookInsertionGymEnv(gymnasium.Env):
    """One scene (env.num_envs=1; in-process by default: env.num_workers=0)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, overrides=(), render_mode: str | None = None, **kwargs):
        require(render_mode in (None, "rgb_array"), f"render_mode={render_mode!r} not allowed; allowed: None, rgb_array")
        self.observation_space, self.action_space = OBSERVATION_SPACE, ACTION_SPACE
        self.render_mode = render_mode
        self.episodes = _Episodes(1, overrides, **kwargs)
        self.task = self.episodes.task
        self.metadata = {**self.metadata, "render_fps": int(self.task.control_hz)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self.episodes.reset(seed=seed)[0], {}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(1, ACTION_DIM)
        obs, reward, terminated, truncated, info = self.episodes.step(a)
        out = self.episodes.outcome(info, 0) if terminated[0] or truncated[0] else {}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), out

    def render(self):
        return self.task.render(0) if self.render_mode == "rgb_array" else None

    def close(self):
        self.episodes.close()
        super().close()


class BookInsertionVectorEnv(VectorEnv):
    """N scenes of one InsertionTask (one scene pool; env.num_workers from the config unless `num_workers` is
    given), stepped together; ended scenes are reset in the same step (AutoresetMode.SAME_STEP)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, overrides=(), num_workers=None, **kwargs):
        self.episodes = _Episodes(num_envs, overrides, num_workers=num_workers, **kwargs)
        self.task = self.episodes.task
        self.num_envs = self.task.n
        self.single_observation_space, self.single_action_space = OBSERVATION_SPACE, ACTION_SPACE
        self.observation_space = batch_space(OBSERVATION_SPACE, self.num_envs)
        self.action_space = batch_space(ACTION_SPACE, self.num_envs)
        self.render_mode = None

    def reset(self, *, seed=None, options: dict | None = None):
        """options["reset_mask"] (N bools): reset only those scenes (default: all)."""
        seed = _seed_of(seed)
        super().reset(seed=seed)
        mask = (options or {}).get("reset_mask")
        return self.episodes.reset(mask, seed=seed), {}

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, ACTION_DIM)
        obs, reward, terminated, truncated, info = self.episodes.step(a)
        ended = terminated | truncated
        infos = {}
        if ended.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            finals = {}
            for i in np.flatnonzero(ended):
                final_obs[i] = obs[i].copy()
                finals[int(i)] = self.episodes.outcome(info, int(i))
            infos = {
                "final_obs": final_obs,
                "_final_obs": ended.copy(),
                "final_info": _batched(finals, self.num_envs),
                "_final_info": ended.copy(),
            }
            obs = self.episodes.reset(ended)
        return obs, reward, terminated, truncated, infos

    def close_extras(self, **kwargs):
        self.episodes.close()


def _batched(outcomes: dict, n: int) -> dict:
    """{scene: outcome dict} -> gymnasium's vector info layout: each key an (n,) array with its "_key" mask."""
    mask = np.zeros(n, bool)
    mask[list(outcomes)] = True
    first = next(iter(outcomes.values()))
    out = {}
    for key, value in first.items():
        if isinstance(value, dict):
            out[key] = _batched({i: o[key] for i, o in outcomes.items()}, n)
        else:
            arr = np.zeros(n, dtype=object if isinstance(value, str) else type(value))
            for i, o in outcomes.items():
                arr[i] = o[key]
            out[key] = arr
        out[f"_{key}"] = mask.copy()
    return out
