"""Training checkpoints: written atomically, checked on load, usable for evaluation.

A checkpoint holds the actor, critic, optimiser, observation-normalisation statistics, the resolved
config, frame count, curriculum stage and RNG states. It is written to a temporary file and renamed,
so a kill never leaves a half-written one. `training_payload` is the one definition of what a
checkpoint holds; `load` / `check_compatible` / `restore_training` / `restore_policy` read it.

A checkpoint's identity is its content: `save` records `content_sha256`, a hash of every value it holds
(tensors by dtype, shape and bytes; the rest by type and value: `content_hash`), and `load` recomputes it,
wherever the file lies and whatever its name. A changed byte is refused, a renamed or copied file is still
the same policy. The shipped policies' manifest (bookrl.manifest) checks the file's sha256 as a second lock.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import torch

from bookrl.control.fusion import ACTION_DIM
from bookrl.errors import BookRLError, require
from bookrl.manifest import verify_shipped
from bookrl.task.book_pose import book_pose_of
from bookrl.task.observation import OBS_DIM

FORMAT = "bookrl-ppo-2"  # bookrl-ppo-1: the same payload without its content hash (tools/seal_checkpoint.py)
LEGACY_FORMATS = ("bookrl-ppo-1",)
HASH_KEY = "content_sha256"
META_KEYS = ("mode", "obs_dim", "act_dim", "hidden", "obs_clip")
POLICY_KEYS = ("actor", "obs_norm", "meta", "frames")  # what evaluating or exporting a policy reads
TRAINING_KEYS = ("critic", "optim", "rng", "sample_counter")  # and what resuming its training reads


def content_hash(payload: dict) -> str:
    """sha256 of a checkpoint's values, independent of how torch serialised them (the envelope's `format` and
    `content_sha256` are not part of it). Written here because torch.save's bytes are not canonical: the same
    tensors saved twice need not give the same file."""
    h = hashlib.sha256()
    _feed(h, {k: v for k, v in payload.items() if k not in ("format", HASH_KEY)})
    return h.hexdigest()


def _feed(h, x) -> None:
    if isinstance(x, torch.Tensor):
        t = x.detach().cpu().contiguous().reshape(-1)
        h.update(f"T{t.dtype}{tuple(x.shape)}:".encode())
        h.update(t.view(torch.uint8).numpy().tobytes())
    elif isinstance(x, np.ndarray):
        h.update(f"A{x.dtype.str}{x.shape}:".encode())
        h.update(np.ascontiguousarray(x).tobytes())
    elif isinstance(x, dict):
        h.update(f"D{len(x)}:".encode())
        for k in sorted(x, key=repr):
            _feed(h, k)
            _feed(h, x[k])
    elif isinstance(x, (list, tuple)):
        h.update(f"{'L' if isinstance(x, list) else 'U'}{len(x)}:".encode())
        for v in x:
            _feed(h, v)
    elif isinstance(x, np.generic):
        _feed(h, x.item())
    elif x is None or isinstance(x, (bool, int, float, str)):
        h.update(f"S{type(x).__name__}:{x!r};".encode())
    else:
        raise TypeError(f"a checkpoint holds tensors, arrays and plain values, not {type(x).__name__}")


def policy_meta(mode: str, hidden, obs_clip: float, robot: str, learner: str = "torchrl", action_squash: str = "tanh") -> dict:
    """The checkpoint's 'meta': what evaluation and export need to rebuild and check the policy. learner: the
    train.learner that wrote it (bookrl.learners.LEARNERS); action_squash: how its mean becomes the deterministic
    action (bookrl.policy.ACTION_SQUASHES). Checkpoints from before these keys are TorchRL's, tanh-squashed."""
    return {
        "mode": mode,
        "obs_dim": OBS_DIM,
        "act_dim": ACTION_DIM,
        "hidden": list(hidden),
        "obs_clip": float(obs_clip),
        "robot": robot,
        "learner": learner,
        "action_squash": action_squash,
    }


def learner_of(data: dict) -> str:
    """The train.learner that wrote a checkpoint ('torchrl' for checkpoints from before the key)."""
    return str(data["meta"].get("learner", "torchrl"))


def action_squash(data: dict) -> str:
    """How a checkpoint's policy turns its mean into the deterministic action: 'tanh' (and for checkpoints from
    before the key) or 'clip' (bookrl.policy.ACTION_SQUASHES)."""
    from bookrl.policy import ACTION_SQUASHES

    squash = str(data["meta"].get("action_squash", "tanh"))
    require(squash in ACTION_SQUASHES, f"checkpoint meta action_squash={squash!r} unknown; allowed: {', '.join(ACTION_SQUASHES)}")
    return squash


def check_learner(data: dict, path, learner: str) -> None:
    """A run continues (or starts from) a checkpoint of its own learner: the critic, optimiser and normaliser
    state of TorchRL's PPO and of Stable-Baselines3's are not each other's (BookRLError in one line)."""
    trained = learner_of(data)
    require(
        trained == learner,
        f"checkpoint '{path}' was written by train.learner={trained}, not {learner}; "
        f"continue it with train.learner={trained}, or start a new run",
    )


def training_payload(actor, critic, optim, obs_norm, stream, frames: int, meta: dict, config: dict, episodes=()) -> dict:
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
        "stage": stream.stage,
        "sample_counter": stream.counter,
        "meta": meta,
        "config": config,
        "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state()},
    }


def save(path, payload: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    body = {k: v for k, v in payload.items() if k not in ("format", HASH_KEY)}
    torch.save({"format": FORMAT, HASH_KEY: content_hash(body), **body}, tmp)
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
        found not in LEGACY_FORMATS,
        f"checkpoint '{path}' has no content hash (format {found}, from before checkpoints carried one); "
        f"if you trust it, seal it once: python tools/seal_checkpoint.py {path}",
    )
    require(
        isinstance(data, dict) and found == FORMAT,
        f"checkpoint '{path}' is not a bookrl checkpoint (format {found}; expected {FORMAT})",
    )
    check_content(data, path)
    meta = data.get("meta")
    require(isinstance(meta, dict), f"checkpoint '{path}' has no 'meta' (controller, sizes); it was not written by bookrl.train")
    missing = [k for k in META_KEYS if k not in meta]
    require(not missing, f"checkpoint '{path}' meta lacks {', '.join(missing)}; it was not written by bookrl.train")
    absent = [k for k in POLICY_KEYS if k not in data]
    require(not absent, f"checkpoint '{path}' has no {', '.join(absent)}; it was not written by bookrl.train")
    return data


def check_content(data: dict, path) -> None:
    """The checkpoint's values hash to the content_sha256 it records (BookRLError naming both if not)."""
    recorded = data.get(HASH_KEY)
    require(isinstance(recorded, str), f"checkpoint '{path}' records no {HASH_KEY}; it was not written by bookrl.train")
    try:
        got = content_hash(data)
    except TypeError as err:
        raise BookRLError(f"checkpoint '{path}' is not a bookrl checkpoint ({err})") from None
    require(
        got == recorded,
        f"checkpoint '{path}' content hashes to {got[:12]}..., it records {recorded[:12]}...: "
        "the file was changed or damaged after it was written",
    )


def identity(data: dict) -> str:
    """A loaded checkpoint's content hash: the policy's name in results, whatever its file is called."""
    return str(data[HASH_KEY])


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


def restore_training(data: dict, actor, critic, optim, obs_norm, stream) -> int:
    """Put a run back where `training_payload` left it (RNG streams included); returns its frame count.
    The curriculum stage is not restored: it follows from the frame count."""
    absent = [k for k in TRAINING_KEYS if k not in data]
    require(not absent, f"checkpoint has no {', '.join(absent)}: a policy can be evaluated from it, not resumed")
    restore_networks(data, actor, critic, obs_norm)
    optim.load_state_dict(data["optim"])
    stream.counter = int(data["sample_counter"])
    torch.set_rng_state(data["rng"]["torch"])
    np.random.set_state(data["rng"]["numpy"])
    return int(data["frames"])


def restore_networks(data: dict, actor, critic, obs_norm) -> None:
    """The actor, critic and observation statistics of a checkpoint (to resume, or to start a fine-tuning run)."""
    actor.load_state_dict(data["actor"])
    critic.load_state_dict(data["critic"])
    obs_norm.load_state_dict(data["obs_norm"])


def restore_policy(data: dict, action_spec):
    """Actor (deterministic use) and a frozen normaliser with the checkpoint's own statistics. A train.learner=sb3
    checkpoint records its normalisation as the affine map SB3's VecNormalize applied (obs_norm "loc" and "scale":
    mean and sqrt(var + 1e-8)), which RunningObsNorm's statistics cannot reproduce: it gets that map itself."""
    from bookrl.policy import affine_obs_normaliser, make_actor, obs_normaliser

    meta = data["meta"]
    actor = make_actor(action_spec, hidden=tuple(meta["hidden"]))
    actor.load_state_dict(data["actor"])
    if learner_of(data) == "sb3":
        return actor, affine_obs_normaliser(data["obs_norm"]["loc"], data["obs_norm"]["scale"], float(meta["obs_clip"]))
    norm = obs_normaliser(meta["obs_clip"])
    norm.load_state_dict(data["obs_norm"])
    norm[0].freeze()
    return actor, norm


def checked_policy(path, cfg) -> dict:
    """The checkpoint at path, checked against cfg's controller, env.observation.book_pose and
    env.control.forward_gate, and bound to the robot, rate, action units and nominal it was trained with
    (bookrl.binding; no env needed: evaluation checks before it builds any scene)."""
    from bookrl.binding import check_binding

    data = load(path)
    check_compatible(data, path, str(cfg.controller.mode), **env_requirements(cfg.env))
    check_binding(data, path, cfg)
    return data


def policy_from(data: dict, env, release_noise=None):
    """(act, normaliser) of a checked checkpoint: act is td -> td with a deterministic "action" (release_noise:
    its release column sampled, bookrl.policy.deterministic); the caller wraps its env in the frozen normaliser
    (a TorchRL transform) so observations are normalised exactly as in training."""
    from bookrl.policy import deterministic

    actor, norm = restore_policy(data, env.action_spec)
    return deterministic(actor, release_noise, squash=action_squash(data)), norm


def load_policy(path, cfg, env):
    """checked_policy then policy_from."""
    return policy_from(checked_policy(path, cfg), env)
