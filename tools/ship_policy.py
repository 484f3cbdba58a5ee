"""Ship a trained policy: copy a run's last checkpoint into policies/, export it, record it in the manifest.

    python tools/ship_policy.py RUN_DIR NAME [--commit SHA] [--eval EVAL_DIR] [--experiment NAME] [--note TEXT]
                                  [--tag recommended] [--parent SHIPPED_NAME] [--checkpoint RUN_DIR/checkpoints/frames_N.pt]
                                  [--force]

RUN_DIR is a `bookrl.train` run directory (checkpoints/last.pt, train_summary.json), or a run parked in
chunks (runs/NAME: last.pt, chunks.json; tools/park_run.py). Writes
policies/NAME.pt (the resumable checkpoint, loadable with checkpoint=policies/NAME.pt), policies/NAME/
(policy.pt TorchScript + policy_meta.json, for bookrl.runtime) and NAME's entry in policies/manifest.json:
every file with its sha256 (bookrl.checkpoint.load verifies it), controller, robot, seed, frames, wall
time, the commit whose code trained it, its training summary and, with --eval, the summary of an
evaluation of it (`bookrl.evaluate`'s summary.json), the physics model it was trained on ("physics": stiff, soft
or custom, read from its configuration) and any --tag. --experiment: the `+experiment=` the policy runs under, for
its export and in the manifest (default: its controller; `deployment` exports the forward gate with it). Every
file must stay under 2 MB.

NAME is a plain file stem (letters, digits, _ - .; not starting with '.'). A NAME the manifest lists, or that
policies/ holds, is refused unless --force (which replaces that policy). Everything is built in a temporary folder
inside policies/ and moved into place once all of it succeeded, the manifest last (a temporary file renamed over
it): on an error policies/ is as it was. Errors are one line, exit code 2.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from bookrl import checkpoint as ckpt
from bookrl import manifest
from bookrl.cli import cli_guard
from bookrl.errors import require

CODE = Path(__file__).resolve().parents[1]  # the repository whose bookrl runs the export
sys.path.insert(0, str(CODE))  # tools.park_run, when run as a script
from tools.park_run import parked_last  # noqa: E402

ROOT = CODE  # the repository shipped into (tests point it, and POLICIES, at a copy)
POLICIES = ROOT / "policies"
NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")  # a plain file stem: policies/NAME.pt, policies/NAME/
EVAL_KEYS = (
    "bank",
    "n",
    "success_rate",
    "success_rate_paper",
    "failures",
    "overlap_mm",
    "overlap_mm_successes",
    "peak_force_n",
    "cpu_isa",
)
# the settings that make a physics model (conf/env/default.yaml = "stiff", conf/env/soft.yaml = "soft")
PHYSICS_KEYS = (
    "physics_hz",
    "solver_iterations",
    "contact.box_contacts",
    "contact.book_stiffness",
    "contact.book_damping",
    "control.drive.gravity_compensation",
    "control.drive.wrench_limit",
    "control.drive.torque_floor_nm",
)


def _pick(env: dict) -> dict:
    out = {}
    for key in PHYSICS_KEYS:
        value = env
        for part in key.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        out[key] = list(value) if isinstance(value, (list, tuple)) else value
    return out


def physics_label(env: dict) -> str:
    """'stiff' (the default model), 'soft' (env=soft) or 'custom': which model a checkpoint's env settings are."""
    from omegaconf import OmegaConf

    from bookrl.config import compose_config

    got = _pick(env)
    for label, overrides in (("stiff", []), ("soft", ["env=soft"])):
        if got == _pick(OmegaConf.to_container(compose_config(overrides).env, resolve=True)):
            return label
    return "custom"


def _file_entry(path: Path, root: Path | None = None) -> dict:
    """A manifest file record of path, named relative to root (default POLICIES)."""
    size = path.stat().st_size
    require(size < manifest.MAX_FILE_BYTES, f"{path}: {size} bytes, shipped files must stay under {manifest.MAX_FILE_BYTES}")
    return {
        "file": path.relative_to(POLICIES if root is None else root).as_posix(),
        "sha256": manifest.sha256(path),
        "bytes": size,
    }


def _trained(run_dir: Path) -> tuple[Path, dict]:
    """(last checkpoint, training summary) of a run dir, or of a run parked in chunks (tools/park_run.py:
    runs/NAME/last.pt + chunks.json, whose wall time is the sum of its chunks')."""
    chunks = run_dir / "chunks.json"
    if not chunks.is_file():
        summary = run_dir / "train_summary.json"
        require(summary.is_file(), f"{summary} not found: RUN_DIR must be a bookrl.train run dir or a parked runs/NAME")
        return run_dir / "checkpoints" / "last.pt", json.loads(summary.read_text())
    parked = json.loads(chunks.read_text())
    last = parked["chunks"][-1]
    summary = {
        "frames": parked["frames"],
        "wall_s": parked["total_wall_s"],
        "transitions_per_s": round(parked["frames"] / parked["total_wall_s"], 1),
        "rollout/success_trailing": last["success_trailing"],
        "chunks": parked["chunks"],
        "commit": ",".join(dict.fromkeys(c["commit"] for c in parked["chunks"])),  # every chunk's code, in order
    }
    return parked_last(run_dir), summary  # its last.pt, or the shipped policy it shares (tools/park_run.py share)


def _args(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("name", help="a plain file stem: letters, digits, _ - . (policies/NAME.pt, policies/NAME/)")
    ap.add_argument(
        "--commit", default=None, help="the commit whose code trained the run (default: the one its training summary records)"
    )
    ap.add_argument("--eval", type=Path, default=None, help="an evaluation run dir of this policy (summary.json)")
    ap.add_argument(
        "--experiment", default=None, help="the +experiment it runs under (export, manifest; default: its controller)"
    )
    ap.add_argument("--note", default="")
    ap.add_argument("--tag", action="append", default=[], help="a manifest tag (repeatable), e.g. --tag recommended")
    ap.add_argument(
        "--checkpoint", type=Path, default=None, help="a checkpoint of the run to ship instead of its last (e.g. frames_*.pt)"
    )
    ap.add_argument("--parent", default=None, help="the shipped policy it was fine-tuned from (init_from), if any")
    ap.add_argument("--force", action="store_true", help="replace a policy already shipped under NAME")
    return ap.parse_args(argv)


def _listing() -> dict:
    path = POLICIES / manifest.MANIFEST
    return json.loads(path.read_text()) if path.is_file() else {"format": 1, "policies": []}


def check_name(name: str, force: bool) -> None:
    """NAME is a plain file stem, and (unless force) neither listed in the manifest nor present in policies/;
    even with force, NAME names nothing of another policy's (nor the manifest)."""
    require(
        NAME.fullmatch(name) is not None,
        f"policy name {name!r} not allowed: a plain file stem of letters, digits, _ - . (not empty, no path separator, "
        "not starting with '.')",
    )
    files = {f["file"] for e in _listing()["policies"] for f in [e, *e.get("export", [])]}
    ours = {f"{name}.pt", f"{name}/policy.pt", f"{name}/policy_meta.json"}
    require(name != manifest.MANIFEST, f"policy name {name!r} not allowed: {POLICIES / name} is the manifest")
    require(
        not any(f == name or f.startswith(f"{name}/") for f in files - ours),
        f"policy name {name!r} not allowed: {POLICIES / name} belongs to another shipped policy",
    )
    if force:
        return
    require(
        f"{name}.pt" not in files,
        f"policy '{name}' is already shipped ({POLICIES / manifest.MANIFEST} lists {name}.pt); "
        "ship it under another name, or --force to replace it",
    )
    present = [p for p in (POLICIES / f"{name}.pt", POLICIES / name) if p.exists() or p.is_symlink()]
    require(not present, f"policy '{name}': {present[0] if present else ''} exists; ship under another name, or --force")


def _export(stage: Path, name: str, experiment: str) -> None:
    """bookrl.export of stage/policies/NAME.pt into stage/policies/NAME, run in stage: the meta records the checkpoint
    as policies/NAME.pt, where it will be, and Hydra's run dir of it stays inside stage."""
    rel = POLICIES.relative_to(ROOT)
    cmd = [sys.executable, "-m", "bookrl.export", f"+experiment={experiment}", f"checkpoint={(rel / f'{name}.pt').as_posix()}"]
    cmd += [f"export.out={(rel / name).as_posix()}", "export.force=true"]  # force: into this ship's own new folder
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(CODE), os.environ.get("PYTHONPATH")) if p)}
    done = subprocess.run(cmd, cwd=stage, env=env)
    require(done.returncode == 0, f"exporting '{name}' failed (bookrl.export exit {done.returncode}); {POLICIES} is unchanged")


def _entry(args, data: dict, summary: dict, commit: str, shadow: Path, experiment: str) -> dict:
    """NAME's manifest entry, its files hashed where they are staged (shadow = stage/policies)."""
    config = data["config"]
    entry = {
        **_file_entry(shadow / f"{args.name}.pt", shadow),
        "export": [_file_entry(shadow / args.name / f, shadow) for f in ("policy.pt", "policy_meta.json")],
        "controller": data["meta"]["mode"],
        "experiment": experiment,
        "robot": data["meta"]["robot"],
        "seed": int(config["seed"]),
        "frames": int(data["frames"]),
        "wall_s": float(summary["wall_s"]),
        "train": {k: config["train"][k] for k in ("total_frames", "num_envs", "rollout_steps", "epochs", "precision")},
        "env": {k: config["env"][k] for k in ("physics_hz", "control_hz", "neighbours")},
        "contact": config["env"]["contact"],
        "physics": physics_label(config["env"]),
        "commit": commit,
        "training_summary": summary,
        "note": args.note,
    }
    if args.parent:
        entry["parent"] = args.parent
    if args.tag:
        entry["tags"] = sorted(set(args.tag))
    if args.eval is not None:
        ev = json.loads((args.eval / "summary.json").read_text())
        entry["evaluation"] = {k: ev[k] for k in EVAL_KEYS if k in ev}
    return entry


def _install(stage: Path, shadow: Path, entry: dict, name: str, force: bool) -> None:
    """NAME.pt and NAME/ renamed from shadow into policies/ (with force, what they replace goes into stage first),
    then the manifest, last, by os.replace of a temporary file. On an error every rename is undone."""
    listing = _listing()  # read again: the manifest as it is now
    require(force or all(e["file"] != entry["file"] for e in listing["policies"]), f"policy '{name}' was shipped meanwhile")
    listing["policies"] = [e for e in listing["policies"] if e["file"] != entry["file"]] + [entry]
    (stage / "replaced").mkdir()
    done = []  # (from, to) of every rename made
    try:
        for item in (f"{name}.pt", name):
            if (POLICIES / item).exists():
                os.rename(POLICIES / item, stage / "replaced" / item)
                done.append((POLICIES / item, stage / "replaced" / item))
            os.rename(shadow / item, POLICIES / item)
            done.append((shadow / item, POLICIES / item))
        tmp = stage / manifest.MANIFEST
        tmp.write_text(json.dumps(listing, indent=1) + "\n")
        os.replace(tmp, POLICIES / manifest.MANIFEST)
    except BaseException:
        for a, b in reversed(done):
            os.rename(b, a)
        raise


def ship(args) -> dict:
    """Check everything, build NAME.pt, NAME/ and its entry in a temporary folder inside policies/, and move them into
    place only once all of it succeeded: on an error policies/ is as it was."""
    check_name(args.name, args.force)
    src, summary = _trained(args.run_dir)
    if args.checkpoint is not None:  # an earlier checkpoint of the run: its own frame count, the run's summary beside it
        src = args.checkpoint
    commit = args.commit or summary.get("commit")
    require(bool(commit), f"{args.run_dir}: its training summary records no commit; pass --commit SHA")
    require(args.eval is None or (args.eval / "summary.json").is_file(), f"{args.eval}: no summary.json (--eval EVAL_DIR)")
    data = ckpt.load(src)
    experiment = args.experiment or data["meta"]["mode"]
    POLICIES.mkdir(exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".ship-{args.name}-", dir=POLICIES))
    try:
        shadow = stage / POLICIES.relative_to(ROOT)  # policies/ as it will be, for what is shipped under NAME
        shadow.mkdir(parents=True)
        shutil.copyfile(src, shadow / f"{args.name}.pt")
        _export(stage, args.name, experiment)
        entry = _entry(args, data, summary, commit, shadow, experiment)
        _install(stage, shadow, entry, args.name, args.force)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return entry


def main(argv=None) -> int:
    entry = ship(_args(argv))
    print(json.dumps({"shipped": entry["file"], "sha256": entry["sha256"], "bytes": entry["bytes"]}))
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
