"""Where an export goes: a new or empty directory that is no shipped policy's export (unless export.force=true),
its files written to temporary names and renamed into place together."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from bookrl.errors import BookRLError, require


def shipped_export(out_dir: Path) -> str | None:
    """'MANIFEST: NAME' when out_dir is (or is inside) a shipped policy's folder NAME/, one that the manifest.json
    beside it lists (policies/NAME/ of policies/manifest.json); else None."""
    from bookrl.manifest import MANIFEST, _entries

    path = Path(out_dir).resolve()
    for folder in (path, *path.parents):
        manifest = folder.parent / MANIFEST
        if folder == folder.parent or not manifest.is_file():
            continue
        with contextlib.suppress(BookRLError, OSError):  # some other manifest.json: not a policy manifest
            for entry in _entries(manifest):
                files = [str(f.get("file", "")) for f in entry.get("export", []) if isinstance(f, dict)]
                names = {str(entry.get("file", "")).removesuffix(".pt"), *(f.split("/")[0] for f in files)}
                if folder.name in names:
                    return f"{manifest}: {folder.name}"
    return None


def check_out_dir(out_dir: Path, force: bool, own=()) -> None:
    """out_dir is new or empty (but for the names in own, which this run itself wrote), and no shipped export:
    else BookRLError naming it, unless force."""
    if force:
        return
    shipped = shipped_export(out_dir)
    require(
        shipped is None,
        f"export.out={out_dir} is a shipped policy's export ({shipped}); export elsewhere, or export.force=true to replace it",
    )
    require(not out_dir.exists() or out_dir.is_dir(), f"export.out={out_dir} is a file, not a directory")
    held = sorted(p.name for p in out_dir.iterdir() if p.name not in own) if out_dir.is_dir() else []
    require(
        not held,
        f"export.out={out_dir} is not empty (holds {', '.join(held[:3])}); export into a new directory, "
        "or export.force=true to overwrite",
    )


def write_atomically(out_dir: Path, writers: dict) -> None:
    """{file name: writer(path)} into out_dir: every file written to a temporary name first, then all renamed into
    place. On an error nothing stays of them (nor out_dir, if this made it)."""
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = {name: out_dir / f".{name}.tmp-{os.getpid()}" for name in writers}
    try:
        for name, write in writers.items():
            write(tmp[name])
        for name in writers:
            os.replace(tmp[name], out_dir / name)
    except BaseException:
        for t in tmp.values():
            t.unlink(missing_ok=True)
        if created:
            with contextlib.suppress(OSError):
                out_dir.rmdir()
        raise
