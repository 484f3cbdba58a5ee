"""Park a training run in git between working sessions, and take it up again from a clean clone.

    python tools/park_run.py park RUN_DIR runs/NAME      # after stopping training with Ctrl-C / SIGINT
    python tools/park_run.py park RUN_DIR runs/NAME --keep 507904 753664   # and periodic checkpoints to evaluate
    python tools/park_run.py unpark runs/NAME RUN_DIR    # in a fresh clone; prints the command that resumes
    python tools/park_run.py share runs/NAME policies/SHIPPED.pt   # its last.pt is that shipped policy: keep one copy
    python tools/park_run.py train runs/NAME RUN_DIR OVERRIDE...   # train or resume runs/NAME to its budget, park it

A paper-scale run (30M transitions, ~3 h here) does not fit in one session, and nothing may depend on
files outside git. `park` copies what resuming needs into runs/NAME (committed): the resumable
checkpoint (last.pt, ~1.7 MB), the run's CSV scalars up to that checkpoint's frame count (so the logs
of the next chunk append without duplicate steps, and the dynamics figure covers the whole run), the
run's Hydra overrides, and one record per chunk in chunks.json (frames, wall time, transitions/s, the
commit that ran it). `unpark` puts them back into a run dir; `bookrl.train` with that `hydra.run.dir`
then continues from the checkpoint and appends to the logs. The whole run's wall time is the sum of
its chunks' (`total_wall_s`). `--keep FRAMES...` also copies the run's periodic checkpoints at those frame
counts (checkpoints/frames_<FRAMES>.pt) into runs/NAME/kept/, the only other checkpoints git keeps of a run.

Nothing is overwritten that is not this run's: `park` refuses a runs/NAME that holds anything but the parked run
this chunk continues (same controller, robot and seed, its last chunk ending where this one starts) and builds
the new runs/NAME beside the old one, renamed into place once complete; `unpark` refuses a run dir that is not
empty unless --force (which replaces its checkpoints/last.pt and logs/). Both refuse a run dir a training is
writing (its lock, bookrl.run_dir.run_dir_lock). `share` replaces a parked run's last.pt by a reference in
chunks.json to the shipped policy that holds the same bytes (git keeps no checkpoint twice); unpark, a continued
park and tools/ship_policy.py read it there.

`train` is one chunk of a run that spans sessions: runs/NAME parked at the budget of its overrides
(train.total_frames) is left as it is; parked part-way, it is unparked into RUN_DIR (new or empty) and resumed; not
parked, it starts. `python -m bookrl.train OVERRIDE... hydra.run.dir=RUN_DIR` trains, and whatever it reached is
parked. SIGINT or SIGTERM to this command is passed on to the training, which checkpoints after its batch; the run
is parked and the exit code is 3 (EXIT_PART_WAY), as whenever the run ends short of its budget, so a script that
evaluates a run after this command stops before evaluating a part-way one.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from bookrl import checkpoint as ckpt
from bookrl.cli import cli_guard
from bookrl.errors import require
from bookrl.manifest import MAX_FILE_BYTES
from bookrl.run_dir import source_commit

ROOT = Path(__file__).resolve().parents[1]
EXIT_PART_WAY = 3  # train: the run is parked short of its budget (stopped, or the session ended); run train again
SHARED_KEY = "last_is_shipped"  # chunks.json: the run's last.pt is this shipped policy (repository-relative path)


def _chunks(dest: Path) -> list[dict]:
    """runs/NAME's chunk records, oldest first ([]: nothing parked there)."""
    path = Path(dest) / "chunks.json"
    return json.loads(path.read_text())["chunks"] if path.is_file() else []


def parked_last(dest: Path) -> Path:
    """A parked run's resumable checkpoint: its last.pt, or the shipped policy its chunks.json names as that file."""
    chunks = Path(dest) / "chunks.json"
    if (Path(dest) / "last.pt").is_file() or not chunks.is_file():
        return Path(dest) / "last.pt"
    shared = json.loads(chunks.read_text()).get(SHARED_KEY)
    return ROOT / shared if shared else Path(dest) / "last.pt"


def share(dest: Path, policy: Path) -> None:
    """dest's last.pt is the shipped `policy` byte for byte: remove it, and name the policy in dest's chunks.json."""
    from bookrl.manifest import sha256

    dest, policy = Path(dest), Path(policy)
    last, chunks = dest / "last.pt", dest / "chunks.json"
    require(chunks.is_file() and last.is_file(), f"{dest} is not a parked run holding its last.pt (chunks.json, last.pt)")
    require(policy.is_file() and sha256(policy) == sha256(last), f"{policy}: not the same bytes as {last}")
    rel = policy.resolve().relative_to(ROOT).as_posix()
    require(rel.startswith("policies/"), f"{policy}: not a shipped policy (under policies/)")
    record = json.loads(chunks.read_text())
    record[SHARED_KEY] = rel
    tmp = chunks.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    os.replace(tmp, chunks)
    last.unlink()
    print(f"{dest}: last.pt is {rel}")


def _copy_scalars(src: Path, dst: Path, max_step: int) -> int:
    """Every CSV under src (TorchRL CSVLogger: rows 'step,value') to dst, keeping rows with step <= max_step
    (a killed run logged batches after its last checkpoint; resuming logs them again). Returns files copied."""
    n = 0
    for f in sorted(src.rglob("*.csv")):
        out = dst / f.relative_to(src)
        out.parent.mkdir(parents=True, exist_ok=True)
        with f.open() as fin, out.open("w", newline="") as fout:
            w = csv.writer(fout)
            for row in csv.reader(fin):
                if row and float(row[0]) <= max_step:
                    w.writerow(row)
        n += 1
    return n


def chunk_record(run_dir: Path, frames: int, previous: list[dict]) -> dict:
    """This chunk's record from the run's train_summary.json, which must belong to last.pt."""
    path = run_dir / "train_summary.json"
    require(path.is_file(), f"{path} not found: stop training with Ctrl-C / SIGINT, which writes it beside last.pt")
    s = json.loads(path.read_text())
    require(
        int(s["frames"]) == frames,
        f"{path} is for {s['frames']} frames, last.pt for {frames}: stop training with Ctrl-C / SIGINT so both are written",
    )
    start = int(s.get("frames_start", previous[-1]["frames"] if previous else 0))
    return {
        "frames_start": start,
        "frames": frames,
        "wall_s": float(s["wall_s"]),
        "transitions_per_s": float(s["transitions_per_s"]),
        "success_trailing": s.get("rollout/success_trailing"),
        "commit": s.get("commit", f"{source_commit()}?"),  # '?': a summary from before the field; HEAD when parked
        "parked": datetime.date.today().isoformat(),
    }


def _parkable(path: Path) -> dict:
    """The checkpoint at path, loaded (so checked) and small enough to commit."""
    data = ckpt.load(path)
    size = path.stat().st_size
    require(size < MAX_FILE_BYTES, f"{path}: {size} bytes; a parked checkpoint must stay under {MAX_FILE_BYTES}")
    return data


def _is_empty(path: Path) -> bool:
    """path does not exist, or is a directory holding nothing but a run-dir lock file."""
    from bookrl.run_dir import LOCK_NAME

    return not path.exists() or (path.is_dir() and all(p.name == LOCK_NAME for p in path.iterdir()))


def _check_same_run(dest: Path, data: dict, record: dict, chunks: list) -> None:
    """dest is new (or empty), or the parked run this chunk continues: a parked run (chunks.json, last.pt) of the
    same controller, robot and seed whose last chunk ends where this one starts. Anything else is another run's."""
    if _is_empty(dest):
        return
    require(
        chunks and parked_last(dest).is_file(),
        f"{dest} exists and is not a parked run (no chunks.json and last.pt): park into a new runs/NAME",
    )
    parked = ckpt.load(parked_last(dest))
    ident = lambda d: (d["meta"]["mode"], d["meta"]["robot"], (d.get("config") or {}).get("seed"))  # noqa: E731
    require(
        ident(parked) == ident(data) and record["frames_start"] == chunks[-1]["frames"],
        f"{dest} holds another run (controller, robot, seed {ident(parked)}, ending at {chunks[-1]['frames']} frames; "
        f"this chunk: {ident(data)} from {record['frames_start']}): park into a new runs/NAME",
    )


def _replace_dir(new: Path, dest: Path, scratch: Path) -> None:
    """new -> dest by renames (an existing dest goes to scratch first, and comes back if the second rename fails)."""
    old = scratch / "old"
    if dest.exists():
        os.rename(dest, old)
    try:
        os.rename(new, dest)
    except BaseException:
        if old.exists():
            os.rename(old, dest)
        raise


def _fill(new: Path, dest: Path, run_dir: Path, last: Path, kept: list, frames: int) -> int:
    """Everything the parked run holds after this chunk, in new: dest's (kept checkpoints), then this chunk's."""
    if dest.is_dir():
        shutil.copytree(dest, new, ignore=lambda d, names: ["logs"] if Path(d) == dest else [])
    new.mkdir(exist_ok=True)
    shutil.copyfile(last, new / "last.pt")
    if kept:
        (new / "kept").mkdir(exist_ok=True)
    for path in kept:
        shutil.copyfile(path, new / "kept" / path.name)
    n = _copy_scalars(run_dir / "logs" / "scalars", new / "logs" / "scalars", frames)
    overrides = run_dir / ".hydra" / "overrides.yaml"
    if overrides.is_file():
        shutil.copyfile(overrides, new / "overrides.yaml")
    return n


def park(run_dir: Path, dest: Path, keep=()) -> dict:
    """run_dir's last.pt (and kept checkpoints, logs, overrides, this chunk's record) into dest, a new runs/NAME or
    the parked run it continues. Built beside dest and renamed into place: on an error dest is as it was."""
    from bookrl.run_dir import checkpoint_path, run_dir_lock

    run_dir, dest = Path(run_dir), Path(dest)
    require(run_dir.is_dir(), f"run dir {run_dir} not found")
    with run_dir_lock(run_dir):  # no training writes it meanwhile
        last = checkpoint_path(run_dir)
        data = _parkable(last)
        kept = [checkpoint_path(run_dir, int(f)) for f in keep]
        for path in kept:  # all checked before anything is copied
            _parkable(path)
        frames = int(data["frames"])
        chunks = _chunks(dest)
        require(
            not chunks or frames > chunks[-1]["frames"],
            f"last.pt is at {frames} frames; {dest} already holds {chunks[-1]['frames'] if chunks else 0}: nothing new to park",
        )
        record = chunk_record(run_dir, frames, chunks)
        _check_same_run(dest, data, record, chunks)
        dest.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix=f".{dest.name}.park-", dir=dest.parent))
        try:
            n = _fill(scratch / "new", dest, run_dir, last, kept, frames)
            chunks.append(record)
            total = round(sum(c["wall_s"] for c in chunks), 1)
            text = json.dumps({"chunks": chunks, "frames": frames, "total_wall_s": total}, indent=1) + "\n"
            (scratch / "new" / "chunks.json").write_text(text)
            _replace_dir(scratch / "new", dest, scratch)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    print(f"parked {run_dir} at {frames} frames in {dest} ({n} scalar logs; {len(chunks)} chunks, {total} s in all)")
    return record


def _move_into(staged: Path, run_dir: Path) -> None:
    """staged/checkpoints/last.pt and staged/logs into run_dir (an existing logs/ moved aside into staged first)."""
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    if (staged / "logs").is_dir():
        if (run_dir / "logs").exists():
            os.rename(run_dir / "logs", staged / "old_logs")
        os.rename(staged / "logs", run_dir / "logs")
    os.replace(staged / "checkpoints" / "last.pt", run_dir / "checkpoints" / "last.pt")


def unpark(src: Path, run_dir: Path, force: bool = False) -> list[str]:
    """src's last.pt and logs into run_dir, new or empty (force: replace its checkpoints/last.pt and logs/)."""
    from bookrl.run_dir import run_dir_lock

    src, run_dir = Path(src), Path(run_dir)
    data = ckpt.load(parked_last(src))
    require(
        force or _is_empty(run_dir),
        f"{run_dir} exists and is not empty; unpark into a new run dir (--force replaces its checkpoints/last.pt and logs)",
    )
    require(not run_dir.exists() or run_dir.is_dir(), f"{run_dir} is not a directory")
    created = not run_dir.exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    with run_dir_lock(run_dir):  # not while a training writes it
        staged = Path(tempfile.mkdtemp(prefix=".unpark-", dir=run_dir))
        try:
            (staged / "checkpoints").mkdir()
            shutil.copyfile(parked_last(src), staged / "checkpoints" / "last.pt")
            if (src / "logs").is_dir():
                shutil.copytree(src / "logs", staged / "logs")
            _move_into(staged, run_dir)
        except BaseException:
            if created:  # a run dir this made: gone again
                shutil.rmtree(run_dir, ignore_errors=True)
            raise
        finally:
            shutil.rmtree(staged, ignore_errors=True)
    overrides = []
    if (src / "overrides.yaml").is_file():
        from omegaconf import OmegaConf

        overrides = [str(o) for o in OmegaConf.load(src / "overrides.yaml") if not str(o).startswith("hydra.")]
    cmd = ["python", "-m", "bookrl.train", *overrides, f"hydra.run.dir={run_dir}"]
    print(f"unparked {src} at {int(data['frames'])} frames into {run_dir}; resume with:\n  {' '.join(cmd)}")
    return cmd


def parked_frames(dest: Path) -> int:
    """The frame count runs/NAME is parked at (0: nothing parked there)."""
    chunks = _chunks(dest)
    return int(chunks[-1]["frames"]) if chunks else 0


def train_chunk(dest: Path, run_dir: Path, overrides: list[str]) -> int:
    """Train runs/NAME (dest) towards its budget in run_dir and park it: 0 once it is parked at its budget,
    EXIT_PART_WAY when it is parked short of it."""
    import signal
    import subprocess

    from bookrl.config import compose_config

    dest, run_dir = Path(dest), Path(run_dir)
    total = int(compose_config(overrides).train.total_frames)  # also refuses bad overrides before anything runs
    done = parked_frames(dest)
    if done >= total:
        print(f"{dest} is parked at {done} frames, its budget ({total}): nothing to train")
        return 0
    require(_is_empty(run_dir), f"run dir {run_dir} exists and is not empty; train a chunk into a new or empty one")
    if done:
        unpark(dest, run_dir)
    # a child process, not bookrl.train in this one: the chunk is the user's command itself (Hydra's run dir and
    # logging, the training's own stop signal), and this process stays free to pass signals on and park after it
    child = subprocess.Popen([sys.executable, "-m", "bookrl.train", *overrides, f"hydra.run.dir={run_dir}"])
    forward = lambda signum, frame: child.send_signal(signum)  # noqa: E731
    previous = {sig: signal.signal(sig, forward) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = child.wait()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    require(code == 0, f"bookrl.train exited with code {code}; {dest} is unchanged, {run_dir} keeps what the run wrote")
    reached = int(park(run_dir, dest)["frames"])
    if reached < total:
        print(f"{dest} is parked part-way, at {reached} of {total} frames; run this command again to resume it")
        return EXIT_PART_WAY
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    p = sub.add_parser("park", help="run dir -> runs/NAME")
    p.add_argument("run_dir", type=Path)
    p.add_argument("dest", type=Path)
    p.add_argument("--keep", nargs="*", default=[], type=int, metavar="FRAMES", help="periodic checkpoints to keep too")
    u = sub.add_parser("unpark", help="runs/NAME -> run dir")
    u.add_argument("src", type=Path)
    u.add_argument("run_dir", type=Path)
    u.add_argument("--force", action="store_true", help="into a non-empty run dir: replace its checkpoints/last.pt and logs")
    s = sub.add_parser("share", help="runs/NAME's last.pt -> a reference to the shipped policy with its bytes")
    s.add_argument("dest", type=Path)
    s.add_argument("policy", type=Path)
    t = sub.add_parser("train", help="train or resume runs/NAME to its budget in a run dir, then park it")
    t.add_argument("dest", type=Path)
    t.add_argument("run_dir", type=Path)
    t.add_argument("overrides", nargs="+", help="bookrl.train's overrides (without hydra.run.dir)")
    args = ap.parse_args(argv)
    if args.what == "train":
        return train_chunk(args.dest, args.run_dir, args.overrides)
    if args.what == "park":
        park(args.run_dir, args.dest, args.keep)
    elif args.what == "share":
        share(args.dest, args.policy)
    else:
        unpark(args.src, args.run_dir, args.force)
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
