"""Shipped policies (policies/): manifest.json lists every shipped file with its sha256, and loading a
listed file checks it, so a changed or truncated policy is refused instead of silently evaluated.

A checkpoint `policies/NAME.pt` is an entry's `file`; its export `policies/NAME/policy.pt` and
`policy_meta.json` are listed in the entry's `export` (paths relative to the manifest's folder).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from bookrl.errors import BookRLError, require

MANIFEST = "manifest.json"
MAX_FILE_BYTES = 2 * 1024 * 1024  # every file git holds for a policy (shipped or parked between chunks) stays below this


def sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _entries(manifest: Path) -> list:
    try:
        entries = json.loads(manifest.read_text())["policies"]
    except (ValueError, KeyError, TypeError):
        raise BookRLError(f"{manifest}: not a policy manifest (a JSON object with a 'policies' list)") from None
    return [e for e in entries if isinstance(e, dict)]


def listed_hash(path) -> tuple[Path, str] | None:
    """(manifest, listed sha256) of `path` from the manifest in its folder or the folder above, or None."""
    path = Path(path).resolve()
    for folder in (path.parent, path.parent.parent):
        manifest = folder / MANIFEST
        if not manifest.is_file():
            continue
        name = path.relative_to(folder).as_posix()
        for entry in _entries(manifest):
            for f in [entry, *entry.get("export", [])]:
                if isinstance(f, dict) and f.get("file") == name:
                    return manifest, str(f.get("sha256"))
    return None


def verify_shipped(path) -> None:
    """A file listed in a manifest must have the listed sha256 (no-op for files no manifest lists)."""
    listed = listed_hash(path)
    if listed is None:
        return
    got = sha256(path)
    require(
        got == listed[1],
        f"'{path}' has sha256 {got[:12]}..., {listed[0].parent.name}/{MANIFEST} lists {listed[1][:12]}...: "
        f"the file was changed or damaged (restore it: git checkout -- {path})",
    )
