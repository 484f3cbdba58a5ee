"""Seal checkpoints and exports written before a policy carried its own content hash.

    python tools/seal_checkpoint.py policies/residual_quick_s0.pt runs/deployment_stage1/last.pt
    python tools/seal_checkpoint.py policies/residual_quick_s0          # an export: policy.pt + policy_meta.json

A checkpoint (format bookrl-ppo-1) is rewritten as bookrl-ppo-2 with the `content_sha256` of its values
(bookrl.checkpoint.content_hash); its values stay exactly as they were. An export's policy_meta.json gains the
sha256 of its policy.pt (`policy_sha256`), which the runtime checks on every load. A file that a manifest lists
must still match the manifest's sha256 before it is sealed (a damaged shipped file is refused, not blessed), and
the manifest entry is updated to the sealed file afterwards. Sealing a sealed file checks it and changes nothing.
Sealing says "I trust this file as it is": run it on files you wrote, not on files you were sent.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import torch

from bookrl import checkpoint as ckpt
from bookrl import manifest
from bookrl.cli import cli_guard
from bookrl.errors import BookRLError, require


def _relist(path: Path) -> None:
    """The manifest entry that lists path gets path's new sha256 and size (no-op if none lists it)."""
    listed = manifest.listed_hash(path)
    if listed is None:
        return
    where = listed[0]
    data = json.loads(where.read_text())
    name = path.resolve().relative_to(where.parent.resolve()).as_posix()
    for entry in data["policies"]:
        for f in [entry, *entry.get("export", [])]:
            if isinstance(f, dict) and f.get("file") == name:
                f["sha256"], f["bytes"] = manifest.sha256(path), path.stat().st_size
    tmp = where.with_name(where.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, where)


def seal_checkpoint(path: Path) -> str:
    manifest.verify_shipped(path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # truncated / not a torch file
        raise BookRLError(f"checkpoint '{path}' is corrupt or not a bookrl checkpoint ({type(err).__name__})") from None
    found = data.get("format") if isinstance(data, dict) else "?"
    if found == ckpt.FORMAT:
        ckpt.load(path)  # checks its content hash
        return "already sealed"
    require(found in ckpt.LEGACY_FORMATS, f"checkpoint '{path}' is not a bookrl checkpoint (format {found})")
    staged = path.with_name(path.name + ".sealed")  # no manifest lists it: load checks its content alone
    try:
        ckpt.save(staged, data)
        sealed = ckpt.load(staged)
        os.replace(staged, path)
    finally:
        staged.unlink(missing_ok=True)
    _relist(path)
    ckpt.load(path)  # and, listed, against the manifest's new sha256
    return f"sealed, content {ckpt.identity(sealed)[:12]}..."


def seal_export(folder: Path) -> str:
    meta_path, policy_path = folder / "policy_meta.json", folder / "policy.pt"
    require(meta_path.is_file(), f"'{folder}' has no policy_meta.json: not an export")
    manifest.verify_shipped(meta_path)
    meta = json.loads(meta_path.read_text())
    if not policy_path.is_file():
        return "nominal only (no policy.pt), nothing to seal"
    manifest.verify_shipped(policy_path)
    digest = manifest.sha256(policy_path)
    if meta.get("policy_sha256") == digest:
        return "already sealed"
    require("policy_sha256" not in meta, f"'{policy_path}' has sha256 {digest[:12]}..., its meta records another")
    meta["policy_sha256"] = digest
    tmp = meta_path.with_name(meta_path.name + ".tmp")
    tmp.write_text(json.dumps(meta, indent=1))
    os.replace(tmp, meta_path)
    _relist(meta_path)
    return f"sealed, policy.pt {digest[:12]}..."


def main(argv=None) -> int:
    paths = [Path(p) for p in (sys.argv[1:] if argv is None else argv)]
    require(paths, "usage: python tools/seal_checkpoint.py CHECKPOINT.pt|EXPORT_DIR ...")
    for p in paths:
        require(p.exists(), f"'{p}' not found")
        print(f"{p}: {seal_export(p) if p.is_dir() else seal_checkpoint(p)}")
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
