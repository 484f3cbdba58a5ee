"""Continuing a run: which checkpoint, what may change, and the logs it appends to.

    resume, state = resume_state(cfg, run_dir / "checkpoints" / "last.pt", mode)   # cfg.resume, else the run's own
    record = resumed_config(cfg, state, resume)   # the recorded configuration, with only RESUMABLE keys updated
    trim_scalar_logs(run_dir / "logs", frames)    # a kill after the last checkpoint: its later steps go, not twice

A resumed run is the same experiment carried further. Only the keys of RESUMABLE may differ from what the run
recorded (how far it goes, how often it logs, checkpoints and evaluates, how many threads and workers it uses, where
its scalars go); any other difference (another robot, rate, clearance, seed, learning rate ...) is refused in one
line naming the key. The checkpoints it writes keep the run's recorded configuration, with the RESUMABLE keys as
this chunk sets them: resuming never rewrites what the run was.
"""

from __future__ import annotations

import copy
import os
import sys
from pathlib import Path

from omegaconf import OmegaConf

from bookrl import checkpoint as ckpt
from bookrl.errors import BookRLError

# The keys a resumed run may set anew (a dotted key covers its whole node).
RESUMABLE = (
    "train.total_frames",
    "train.log_every_batches",
    "train.checkpoint_every_frames",
    "train.eval_every_frames",
    "train.eval_n",
    "train.torch_threads",
    "train.collector",  # where transitions are collected: a resumed run's scenario streams continue on other rows
    "env.num_workers",
    "env.num_envs",  # the evaluation command's batch; training's is train.num_envs
    "env.visuals",
    "logger",
    "resume",
)
# Nodes that configure other commands (evaluate, bench, rollout, protocol, export): not part of a training run.
OTHER_COMMANDS = ("eval", "bench", "rollout", "protocol", "export", "checkpoint", "transfer")


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _covered(key: str, roots) -> bool:
    return any(key == r or key.startswith(r + ".") for r in roots)


def _show(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return "null" if v is None else str(v)


def resumed_config(cfg, state: dict, path) -> dict:
    """The configuration a resumed run carries on with: the checkpoint's recorded one, with the RESUMABLE keys
    (and keys added to the schema since it was written, noted on stderr) as cfg sets them. BookRLError naming the
    first other key cfg sets differently."""
    now = OmegaConf.to_container(cfg, resolve=True)
    recorded = state.get("config")
    if not isinstance(recorded, dict):
        raise BookRLError(f"checkpoint '{path}' has no saved config; it was not written by bookrl.train")
    old, new = _flat(recorded), _flat(now)
    for key, value in new.items():
        if _covered(key, RESUMABLE + OTHER_COMMANDS) or key not in old or old[key] == value:
            continue
        raise BookRLError(
            f"resume: {key}={_show(value)} differs from the run's recorded {key}={_show(old[key])} "
            f"(checkpoint '{path}'); a resumed run keeps its configuration, only {', '.join(RESUMABLE[:-1])} may "
            "change; start a new run (another hydra.run.dir) for another setting"
        )
    added = sorted(k for k in new if k not in old and not _covered(k, RESUMABLE + OTHER_COMMANDS))
    if added:
        print(f"note: the run's record has no {', '.join(added)} (added since); resumed with the current values", file=sys.stderr)
    record = copy.deepcopy(recorded)
    for key, value in new.items():
        if not _covered(key, OTHER_COMMANDS) and (_covered(key, RESUMABLE) or key not in old):
            _set(record, key, value)
    return record


def _set(tree: dict, key: str, value) -> None:
    *parents, leaf = key.split(".")
    for part in parents:
        if not isinstance(tree.get(part), dict):
            tree[part] = {}
        tree = tree[part]
    tree[leaf] = value


def trim_scalar_logs(log_dir: Path, frames: int) -> int:
    """Drop the rows logged after step `frames` from every CSV scalar file under log_dir/scalars (TorchRL's
    CSVLogger: one 'step,value' line per call), each file rewritten atomically; returns how many rows went.
    A run killed after its last checkpoint resumes from it and logs those steps again: once, not twice."""
    dropped = 0
    for path in sorted((Path(log_dir) / "scalars").rglob("*.csv")):
        lines = path.read_text().splitlines(keepends=True)
        kept = [line for line in lines if _step(line) is None or _step(line) <= frames]
        if len(kept) == len(lines):
            continue
        dropped += len(lines) - len(kept)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text("".join(kept))
        os.replace(tmp, path)
    return dropped


def _step(line: str) -> int | None:
    head = line.split(",", 1)[0].strip()
    try:
        return int(float(head))
    except ValueError:
        return None  # a header or a torn last line


def resume_state(cfg, last_path: Path, mode: str):
    """(path, checkpoint) to continue from: cfg.resume, else the run dir's own last.pt; (None, None) if neither.
    Checked for this controller, sizes, observation, forward gate, train.hidden, train.learner, and the resume rules
    above."""
    resume = cfg.resume if cfg.resume is not None else (last_path if last_path.exists() else None)
    if resume is None:
        return None, None
    state = ckpt.load(resume)
    ckpt.check_compatible(state, resume, mode, hidden=list(cfg.train.hidden), **ckpt.env_requirements(cfg.env))
    ckpt.check_learner(state, resume, learner_of_cfg(cfg))
    absent = [k for k in ckpt.TRAINING_KEYS if k not in state]
    if absent:
        raise BookRLError(f"checkpoint '{resume}' has no {', '.join(absent)}: a policy can be evaluated from it, not resumed")
    resumed_config(cfg, state, resume)
    return resume, state


def init_state(cfg, mode: str) -> dict:
    """The checkpoint cfg.init_from names, checked for this controller, observation and action sizes and
    train.hidden. Its book pose may differ from env.observation.book_pose: fine-tuning onto the pose the
    hardware sees is one use (conf/experiment/deployment.yaml). It was written by the same train.learner."""
    state = ckpt.load(cfg.init_from)
    ckpt.check_compatible(state, cfg.init_from, mode, hidden=list(cfg.train.hidden))
    ckpt.check_learner(state, cfg.init_from, learner_of_cfg(cfg))
    return state


def learner_of_cfg(cfg) -> str:
    """cfg's train.learner ('torchrl' where a config has no such key)."""
    return str(OmegaConf.select(cfg, "train.learner", default="torchrl"))
