"""A training run's directory: where its checkpoints go, the lock of the process writing it, the code it ran.

RUN_DIR/checkpoints/last.pt              checkpoint_path(run_dir)
RUN_DIR/checkpoints/frames_<n>.pt        checkpoint_path(run_dir, n)
RUN_DIR/.lock                            run_dir_lock: flock-ed by bookrl.train / tools/park_run.py
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from pathlib import Path

from bookrl.errors import BookRLError


def checkpoint_path(run_dir: Path, frames: int | None = None) -> Path:
    """<run dir>/checkpoints/last.pt, or the periodic checkpoint frames_<frames>.pt beside it."""
    return run_dir / "checkpoints" / ("last.pt" if frames is None else f"frames_{frames:09d}.pt")


LOCK_NAME = ".lock"  # RUN_DIR/.lock: flock-ed by the process writing the run dir (bookrl.train, tools/park_run.py)


_HELD_LOCKS: set[int] = set()  # descriptors of the run-dir locks this process holds


def _drop_locks_in_child() -> None:
    """A forked child (a simulation worker) closes its copies of the lock descriptors: the lock is the parent's
    alone, and is gone the moment the parent dies (closing a copy does not release the parent's lock)."""
    for fd in _HELD_LOCKS:
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD_LOCKS.clear()


os.register_at_fork(after_in_child=_drop_locks_in_child)


@contextlib.contextmanager
def run_dir_lock(run_dir: Path):
    """Hold the exclusive lock of an existing run dir (fcntl.flock on RUN_DIR/.lock) inside; BookRLError at once,
    with nothing touched, if another process holds it. The kernel releases it when the holder exits, killed or not,
    so a dead run's dir is never left locked (the .lock file that stays is not the lock)."""
    import fcntl

    fd = os.open(Path(run_dir) / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # BlockingIOError: held by another process
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
        os.close(fd)
        pid = f" (pid {holder})" if holder.isdigit() else ""
        raise BookRLError(
            f"run dir {run_dir}: another process{pid} is writing it; wait for it to end, stop it, or use another run dir"
        ) from None
    _HELD_LOCKS.add(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)  # who holds it, for the message above
        yield
    finally:
        _HELD_LOCKS.discard(fd)
        os.close(fd)  # releases the lock


def refuse_a_busy_run_dir(argv) -> None:
    """BookRLError (run_dir_lock's) when an explicit hydra.run.dir=DIR among the command-line arguments is a run dir
    another training holds: checked before Hydra writes its own files (.hydra/, the log) into it."""
    for arg in argv:
        if arg.startswith("hydra.run.dir="):
            run_dir = Path(arg.split("=", 1)[1])
            if (run_dir / LOCK_NAME).is_file():
                with run_dir_lock(run_dir):  # taken and released at once: free, or refused
                    pass


# Trained artefacts, not code: a run parked into runs/ (or a policy shipped) between two chunks of a training leaves
# the code as it was, and the next chunk's commit is not marked dirty for it.
ARTEFACT_DIRS = ("runs", "policies")


def source_commit(here: Path | None = None) -> str:
    """The commit of the code that runs (short hash, '-dirty' with uncommitted changes to tracked files outside
    ARTEFACT_DIRS), or 'unknown' outside a git checkout: recorded in train_summary.json when the run starts.
    here: a folder of the checkout (default: this package's)."""
    here = Path(__file__).resolve().parent if here is None else Path(here)
    code = ["--", ":(top)", *(f":(top,exclude){d}" for d in ARTEFACT_DIRS)]
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "-uno", *code], capture_output=True, text=True)
    except OSError:
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
