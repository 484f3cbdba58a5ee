"""Training checkpoints: written atomically, checked on load, usable for evaluation.

A checkpoint holds the actor, critic, optimiser, observation-normalisation statistics, the resolved
config, frame count, curriculum stage and RNG states. It is written to a temporary file and renamed,
so a kill never leaves a half-written one. `training_payload` is the one definition of what a
checkpoint holds; `load` / `check_compatible` / `restore_training` / `restore_policy` read it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from bookrl.control.fusion import ACTION_DIM
from bookrl.errors import BookRLError, require
from bookrl.manifest import verify_shipped
from bookrl.task.book_pose import book_pose_of
from bookrl.task.observation import OBS_DIM

FORMAT = "bookrl-ppo-1"
META_KEYS = ("mode", "obs_dim", "act_dim", "hidden", "obs_clip")


def policy_meta(mode: str, hidden, obs_clip: float, robot: str) -> dict:
    """The checkpoint's 'meta': what evaluation and export need to rebuild and check the policy."""
    return {
        "mode": mode,
        "obs_dim": OBS_DIM,
        "act_dim": ACTION_DIM,
        "hidden": list(hidden),
        "obs_clip": float(obs_clip),
        "robot": robot,
    }


def training_payload(actor, critic, optim, obs_norm, task, frames: int, meta: dict, config: dict, episodes=()) -> dict:
    """Everything a run resumes from: networks, optimiser, normaliser statistics, progress, RNG states, and the
    episodes of the trailing statistics window (episodes: (frame, success, mode, slot, length) tuples), so a
    resumed run's rollout/* scalars continue over the same window instead of restarting from an empty one."""
    return {
        "episode_window": [tuple(e) for e in episodes],
        "actor": actor.state_dict(),
        "critic": critic.state_dict(),
        "optim": optim.state_dict(),
        "obs_norm": obs_norm.state_dict(),
        "frames": frames,
        "stage": task.stream.stage,
        "sample_counter": task.stream.counter,
        "meta": meta,
        "config": config,
        "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state()},
    }


def save(path, payload: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": FORMAT, **payload}, tmp)
    os.replace(tmp, path)
    return path


def load(path) -> dict:
    path = Path(path)
    if path.is_dir():
        inside = [p for p in (path / "checkpoints" / "last.pt", path / "last.pt") if p.is_file()]
        raise BookRLError(
            f"checkpoint '{path}' is a directory; pass a checkpoint file"
            + (f", e.g. {inside[0]}" if inside else " (a run's <run dir>/checkpoints/last.pt)")
        )
    require(path.is_file(), f"checkpoint '{path}' not found")
    verify_shipped(path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # truncated / not a torch file
        raise BookRLError(f"checkpoint '{path}' is corrupt or not a bookrl checkpoint ({type(err).__name__})") from None
    found = data.get("format") if isinstance(data, dict) else "?"
    require(
        isinstance(data, dict) and found == FORMAT,
        f"checkpoint '{path}' is not a bookrl checkpoint (format {found}; expected {FORMAT})",
    )
    meta = data.get("meta")
    require(isinstance(meta, dict), f"checkpoint '{path}' has no 'meta' (controller, sizes); it was not written by bookrl.train")
    missing = [k for k in META_KEYS if k not in meta]
    require(not missing, f"checkpoint '{path}' meta lacks {', '.join(missing)}; it was not written by bookrl.train")
    return data


def origin(data: dict) -> dict:
    """Where a policy comes from, for results rows: its training seed (None if unrecorded), the transitions
    it was trained for (train_frames; a fine-tuned run counts its own) and whether it was fine-tuned from
    another policy (init_from; its own training is not in train_frames)."""
    config = data.get("config") or {}
    seed = config.get("seed")
    return {
        "seed": int(seed) if seed is not None else None,
        "train_frames": int(data["frames"]),
        "fine_tuned": config.get("init_from") is not None,
    }


def trained_book_pose(data: dict) -> str:
    """env.observation.book_pose the checkpoint was trained with ('true' for checkpoints from before the key)."""
    return book_pose_of((data.get("config") or {}).get("env") or {})


def trained_forward_gate(data: dict) -> bool:
    """env.control.forward_gate the checkpoint was trained with (False for checkpoints from before the key)."""
    control = ((data.get("config") or {}).get("env") or {}).get("control") or {}
    return bool(control.get("forward_gate", False))


def check_forward_gate(data: dict, path, forward_gate: bool) -> None:
    """A policy trained with the forward gate runs with it; one trained with the paper's fusion may run either way."""
    require(
        forward_gate or not trained_forward_gate(data),
        f"checkpoint '{path}' was trained with env.control.forward_gate=true, not false; "
        "use env.control.forward_gate=true (+experiment=deployment sets it)",
    )


def env_requirements(env) -> dict:
    """What of an env (cfg.env) a checkpoint must fit, as check_compatible's keywords: the observation's book pose
    and the forward gate."""
    return {"book_pose": book_pose_of(env), "forward_gate": bool(env.control.forward_gate)}


def check_compatible(
    data: dict,
    path,
    mode: str,
    obs_dim: int = OBS_DIM,
    act_dim: int = ACTION_DIM,
    hidden=None,
    book_pose: str | None = None,
    forward_gate: bool | None = None,
) -> None:
    """The checkpoint fits this controller and env (and, to resume training, train.hidden; given book_pose,
    the book pose of the observation: a policy is evaluated with the book pose it was trained with; given
    forward_gate, env.control.forward_gate: a policy trained with the gate runs with it. The other direction is
    allowed: a policy trained with the paper's fusion may be deployed with the gate, +experiment=deployment)."""
    saved = data.get("meta")
    require(
        isinstance(saved, dict) and all(k in saved for k in META_KEYS),
        f"checkpoint '{path}' has no complete 'meta'; it was not written by bookrl.train",
    )
    require(
        saved["mode"] == mode,
        f"checkpoint '{path}' was trained as controller '{saved['mode']}', not '{mode}'; use +experiment={saved['mode']}",
    )
    require(
        saved["obs_dim"] == obs_dim and saved["act_dim"] == act_dim,
        f"checkpoint '{path}' has observation/action size {saved['obs_dim']}/{saved['act_dim']}; "
        f"this env has {obs_dim}/{act_dim}",
    )
    if book_pose is not None:
        trained = trained_book_pose(data)
        require(
            trained == book_pose,
            f"checkpoint '{path}' was trained with env.observation.book_pose={trained}, not {book_pose}; "
            f"use env.observation.book_pose={trained}",
        )
    if forward_gate is not None:
        check_forward_gate(data, path, forward_gate)
    if hidden is not None:
        have = [int(h) for h in saved["hidden"]]
        require(
            have == [int(h) for h in hidden],
            f"train.hidden={list(hidden)} does not match checkpoint '{path}' (hidden {have}); "
            f"resume with train.hidden=[{','.join(map(str, have))}] or start a new run",
        )


def restore_training(data: dict, actor, critic, optim, obs_norm, task) -> int:
    """Put a run back where `training_payload` left it (RNG streams included); returns its frame count.
    The curriculum stage is not restored: it follows from the frame count."""
    restore_networks(data, actor, critic, obs_norm)
    optim.load_state_dict(data["optim"])
    task.stream.counter = int(data["sample_counter"])
    torch.set_rng_state(data["rng"]["torch"])
    np.random.set_state(data["rng"]["numpy"])
    return int(data["frames"])


def restore_networks(data: dict, actor, critic, obs_norm) -> None:
    """The actor, critic and observation statistics of a checkpoint (to resume, or to start a fine-tuning run)."""
    actor.load_state_dict(data["actor"])
    critic.load_state_dict(data["critic"])
    obs_norm.load_state_dict(data["obs_norm"])


def restore_policy(data: dict, action_spec):
    """Actor (deterministic use) and a frozen normaliser with the checkpoint's own statistics."""
    from bookrl.policy import make_actor, obs_normaliser

    meta = data["meta"]
    actor = make_actor(action_spec, hidden=tuple(meta["hidden"]))
    actor.load_state_dict(data["actor"])
    norm = obs_normaliser(meta["obs_clip"])
    norm.load_state_dict(data["obs_norm"])
    norm[0].freeze()
    return actor, norm


def checked_policy(path, cfg) -> dict:
    """The checkpoint at path, checked against cfg's controller, env.observation.book_pose and
    env.control.forward_gate (no env needed: evaluation checks before it builds any scene)."""
    data = load(path)
    check_compatible(data, path, str(cfg.controller.mode), **env_requirements(cfg.env))
    return data


def policy_from(data: dict, env, release_noise=None):
    """(act, normaliser) of a checked checkpoint: act is td -> td with a deterministic "action" (release_noise:
    its release column sampled, bookrl.policy.deterministic); the caller wraps its env in the frozen normaliser
    (a TorchRL transform) so observations are normalised exactly as in training."""
    from bookrl.policy import deterministic

    actor, norm = restore_policy(data, env.action_spec)
    return deterministic(actor, release_noise), norm


def load_policy(path, cfg, env):
    """checked_policy then policy_from."""
    return policy_from(checked_policy(path, cfg), env)
