"""Training checkpoints: written atomically, checked on load, usable for evaluation.

A checkpoint holds the actor, critic, optimiser, observation-normalisation statistics, the resolved
config, frame count, curriculum stage and RNG states. It is written to a temporary file and renamed,
so a kill never leaves a half-written one.
"""
from __future__ import annotations

import os
from pathlib import Path

import torch

from bookrl.errors import BookRLError, require

FORMAT = "bookrl-ppo-1"


def save(path, payload: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": FORMAT, **payload}, tmp)
    os.replace(tmp, path)
    return path


def load(path) -> dict:
    path = Path(path)
    require(path.is_file(), f"checkpoint '{path}' not found")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # truncated / not a torch file
        raise BookRLError(f"checkpoint '{path}' is corrupt or not a bookrl checkpoint ({type(err).__name__})") from None
    require(isinstance(data, dict) and data.get("format") == FORMAT,
            f"checkpoint '{path}' is not a bookrl checkpoint (format {data.get('format') if isinstance(data, dict) else '?'}; expected {FORMAT})")
    return data


def check_compatible(data: dict, path, mode: str, obs_dim: int = 12, act_dim: int = 6) -> None:
    saved = data["meta"]
    require(saved["mode"] == mode,
            f"checkpoint '{path}' was trained as controller '{saved['mode']}', not '{mode}'; use +experiment={saved['mode']}")
    require(saved["obs_dim"] == obs_dim and saved["act_dim"] == act_dim,
            f"checkpoint '{path}' has observation/action size {saved['obs_dim']}/{saved['act_dim']}; this env has {obs_dim}/{act_dim}")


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


def load_policy(path, cfg, env):
    """(act, normaliser): act is td -> td with a deterministic "action"; the caller wraps its env in the
    frozen normaliser (a TorchRL transform) so observations are normalised exactly as in training."""
    from bookrl.policy import deterministic

    data = load(path)
    check_compatible(data, path, str(cfg.controller.mode))
    actor, norm = restore_policy(data, env.action_spec)
    return deterministic(actor), norm
