"""Park a training run in git between working sessions, and take it up again from a clean clone.

    python tools/park_run.py park RUN_DIR runs/NAME      # after stopping training with Ctrl-C / SIGINT
    python tools/park_run.py park RUN_DIR runs/NAME --keep 507904 753664   # and periodic checkpoints to evaluate
    python tools/park_run.py unpark runs/NAME RUN_DIR    # in a fresh clone; prints the command that resumes

A paper-scale run (30M transitions, ~3 h here) does not fit in one session, and nothing may depend on
files outside git. `park` copies what resuming needs into runs/NAME (committed): the resumable
checkpoint (last.pt, ~1.7 MB), the run's CSV scalars up to that checkpoint's frame count (so the logs
of the next chunk append without duplicate steps, and the dynamics figure covers the whole run), the
run's Hydra overrides, and one record per chunk in chunks.json (frames, wall time, transitions/s, the
commit that ran it). `unpark` puts them back into a run dir; `bookrl.train` with that `hydra.run.dir`
then continues from the checkpoint and appends to the logs. The whole run's wall time is the sum of
its chunks' (`total_wall_s`). `--keep FRAMES...` also copies the run's periodic checkpoints at those frame
counts (checkpoints/frames_<FRAMES>.pt) into runs/NAME/kept/, the only other checkpoints git keeps of a run.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import shutil
import sys
from pathlib import Path

from bookrl import checkpoint as ckpt
from bookrl.cli import cli_guard
from bookrl.errors import require
from bookrl.manifest import MAX_FILE_BYTES
from bookrl.training import source_commit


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


def park(run_dir: Path, dest: Path, keep=()) -> dict:
    from bookrl.training import checkpoint_path

    last = checkpoint_path(run_dir)
    data = _parkable(last)
    kept = [checkpoint_path(run_dir, int(f)) for f in keep]
    for path in kept:  # all checked before anything is copied
        _parkable(path)
    frames = int(data["frames"])
    chunks_path = dest / "chunks.json"
    chunks = json.loads(chunks_path.read_text())["chunks"] if chunks_path.is_file() else []
    require(
        not chunks or frames > chunks[-1]["frames"],
        f"last.pt is at {frames} frames; {dest} already holds {chunks[-1]['frames'] if chunks else 0}: nothing new to park",
    )
    record = chunk_record(run_dir, frames, chunks)
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(last, dest / "last.pt")
    if kept:
        (dest / "kept").mkdir(exist_ok=True)
    for path in kept:
        shutil.copyfile(path, dest / "kept" / path.name)
    if (dest / "logs").exists():
        shutil.rmtree(dest / "logs")
    n = _copy_scalars(run_dir / "logs" / "scalars", dest / "logs" / "scalars", frames)
    overrides = run_dir / ".hydra" / "overrides.yaml"
    if overrides.is_file():
        shutil.copyfile(overrides, dest / "overrides.yaml")
    chunks.append(record)
    total = round(sum(c["wall_s"] for c in chunks), 1)
    chunks_path.write_text(json.dumps({"chunks": chunks, "frames": frames, "total_wall_s": total}, indent=1) + "\n")
    print(f"parked {run_dir} at {frames} frames in {dest} ({n} scalar logs; {len(chunks)} chunks, {total} s in all)")
    return record


def unpark(src: Path, run_dir: Path) -> list[str]:
    data = ckpt.load(src / "last.pt")
    last = run_dir / "checkpoints" / "last.pt"
    require(not last.exists(), f"{last} exists; unpark into a new run dir (it would be overwritten)")
    last.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / "last.pt", last)
    if (src / "logs").is_dir():
        shutil.copytree(src / "logs", run_dir / "logs", dirs_exist_ok=True)
    overrides = []
    if (src / "overrides.yaml").is_file():
        from omegaconf import OmegaConf

        overrides = [str(o) for o in OmegaConf.load(src / "overrides.yaml") if not str(o).startswith("hydra.")]
    cmd = ["python", "-m", "bookrl.train", *overrides, f"hydra.run.dir={run_dir}"]
    print(f"unparked {src} at {int(data['frames'])} frames into {run_dir}; resume with:\n  {' '.join(cmd)}")
    return cmd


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
    args = ap.parse_args(argv)
    if args.what == "park":
        park(args.run_dir, args.dest, args.keep)
    else:
        unpark(args.src, args.run_dir)
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
