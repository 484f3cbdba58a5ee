"""Ship a trained policy: copy a run's last checkpoint into policies/, export it, record it in the manifest.

    python tools/ship_policy.py RUN_DIR NAME [--commit SHA] [--eval EVAL_DIR] [--experiment NAME] [--note TEXT]
                                  [--tag recommended] [--parent SHIPPED_NAME] [--checkpoint RUN_DIR/checkpoints/frames_N.pt]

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
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

from bookrl import checkpoint as ckpt
from bookrl import manifest

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "policies"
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


def _file_entry(path: Path) -> dict:
    size = path.stat().st_size
    if size >= manifest.MAX_FILE_BYTES:
        raise SystemExit(f"{path}: {size} bytes, shipped files must stay under {manifest.MAX_FILE_BYTES}")
    return {"file": str(path.relative_to(POLICIES)), "sha256": manifest.sha256(path), "bytes": size}


def _trained(run_dir: Path) -> tuple[Path, dict]:
    """(last checkpoint, training summary) of a run dir, or of a run parked in chunks (tools/park_run.py:
    runs/NAME/last.pt + chunks.json, whose wall time is the sum of its chunks')."""
    chunks = run_dir / "chunks.json"
    if not chunks.is_file():
        return run_dir / "checkpoints" / "last.pt", json.loads((run_dir / "train_summary.json").read_text())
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
    return run_dir / "last.pt", summary


def _args():
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("name")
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
    return ap.parse_args()


def main():
    args = _args()
    src, summary = _trained(args.run_dir)
    if args.checkpoint is not None:  # an earlier checkpoint of the run: its own frame count, the run's summary beside it
        src = args.checkpoint
    commit = args.commit or summary.get("commit")
    if not commit:
        raise SystemExit(f"{args.run_dir}: its training summary records no commit; pass --commit SHA")
    data = ckpt.load(src)
    POLICIES.mkdir(exist_ok=True)
    dst = POLICIES / f"{args.name}.pt"
    shutil.copyfile(src, dst)
    mode = data["meta"]["mode"]
    experiment = args.experiment or mode
    # the export's meta records the checkpoint path: relative to the repository, nothing of this machine
    cmd = [sys.executable, "-m", "bookrl.export", f"+experiment={experiment}", f"checkpoint={dst.relative_to(ROOT)}"]
    subprocess.run([*cmd, f"export.out={(POLICIES / args.name).relative_to(ROOT)}"], cwd=ROOT, check=True)
    config = data["config"]
    entry = {
        **_file_entry(dst),
        "export": [_file_entry(POLICIES / args.name / f) for f in ("policy.pt", "policy_meta.json")],
        "controller": mode,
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
    manifest_path = POLICIES / manifest.MANIFEST
    listing = json.loads(manifest_path.read_text()) if manifest_path.is_file() else {"format": 1, "policies": []}
    listing["policies"] = [e for e in listing["policies"] if e["file"] != entry["file"]] + [entry]
    manifest_path.write_text(json.dumps(listing, indent=1) + "\n")
    print(json.dumps({"shipped": entry["file"], "sha256": entry["sha256"], "bytes": entry["bytes"]}))


if __name__ == "__main__":
    main()
