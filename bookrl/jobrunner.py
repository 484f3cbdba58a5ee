"""One job of a job list (bookrl.joblist), run as `python -m bookrl.jobs` runs each: the Hydra task, its callback.

run_job runs `python -m MODULE ARGS` in the list's cwd, its stdout and stderr to OUT/NAME.log, and prints
`NAME: WALL s  LAST` (the command's last line: its JSON summary) when it exits 0. The command is a subprocess, so
its output, its files and its exit code are the command's own, whichever Hydra launcher started the job.

A failed job (a non-zero exit) writes one line into PLAN.failed beside the list. Every job polls for that file: one
still running stops its command, one not yet started does not start. At the end of the run, Failures (the app's
Hydra callback, in the launching process) prints each line of it and exits 1. So the first failure stops the whole
run with one line, as long as the jobs share the file system the list is on (a cluster's shared one too).

The app's config (conf/jobs.yaml) takes the sweep of every job's name from the list itself (the `jobs.names`
resolver) and puts Hydra's own record of the run (multirun.yaml) beside the list (`jobs.dir`).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from bookrl.errors import BookRLError, require
from bookrl.joblist import Job, load_plan, sweep_of

POLL_S = 0.5  # how often a running job looks for another's failure
STOP_S = 30.0  # how long a stopped command has to exit before it is killed
SUMMARY_CHARS = 160

OmegaConf.register_new_resolver("jobs.dir", lambda plan: str(Path(plan).parent), replace=True)
OmegaConf.register_new_resolver("jobs.names", lambda plan: sweep_of([j.name for j in load_plan(plan).jobs]), replace=True)


def failed_path(plan: str | Path) -> Path:
    return Path(plan).with_suffix(".failed")


def last_line(path: Path) -> str:
    try:
        lines = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return lines[-1].strip() if lines else ""


def shown(path: Path) -> str:
    """The path relative to the working directory where it lies under it, as the scripts name their logs."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _record(failed: Path, message: str) -> None:
    with open(failed, "a") as f:  # one write of one line: concurrent jobs' lines do not interleave
        f.write(" ".join(message.split()) + "\n")


def _run(job: Job, cwd: str, log: Path, failed: Path) -> int | None:
    """The command's exit code, or None when it was stopped because another job failed."""
    with open(log, "wb") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", job.module, *job.args], cwd=cwd, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
        )
        try:
            while True:
                try:
                    return proc.wait(timeout=POLL_S)
                except subprocess.TimeoutExpired:
                    if failed.exists():
                        return None
        finally:  # stopped, or this job was interrupted: the command ends with it
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=STOP_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


def run_job(cfg: DictConfig) -> dict:
    """The Hydra task of `python -m bookrl.jobs`: run the job cfg.job of the job list cfg.plan."""
    failed = failed_path(cfg.plan)
    try:
        plan = load_plan(cfg.plan)
        job = plan.job(str(cfg.job))
    except BookRLError as err:
        _record(failed, f"error: {err}")
        return {"job": str(cfg.job), "status": "error"}
    if failed.exists():  # a job failed before this one started
        return {"job": job.name, "status": "not started"}
    log = plan.out / f"{job.name}.log"
    t0 = time.monotonic()
    try:
        log.parent.mkdir(parents=True, exist_ok=True)
        rc = _run(job, plan.cwd, log, failed)
    except OSError as err:
        _record(failed, f"error: {job.name} did not start: {err}")
        return {"job": job.name, "status": "error"}
    if rc is None:
        return {"job": job.name, "status": "stopped"}
    wall, last = int(time.monotonic() - t0), last_line(log)
    if rc != 0:
        _record(failed, f"error: {job.name} failed (exit {rc}), see {shown(log)}: {last}")
        return {"job": job.name, "status": "failed", "exit": rc}
    print(f"{job.name}: {wall} s  {last[:SUMMARY_CHARS]}", flush=True)
    return {"job": job.name, "status": "done", "wall_s": wall}


def _usage(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


class Failures(Callback):
    """Checks the job list before any job starts (one line, exit 2) and reports the jobs' failures at the end of the
    run (one line each, exit 1). Runs in the launching process, for a single job and for a multirun alike."""

    def _start(self, config: DictConfig, one_job: bool) -> None:
        missing = [k for k in (("plan", "job") if one_job else ("plan",)) if OmegaConf.is_missing(config, k)]
        if missing:
            _usage(f"give {' and '.join(f'{k}=' for k in missing)} (python -m bookrl.jobs --help)")
        try:
            plan = load_plan(config.plan)
            require(bool(plan.jobs), f"{config.plan}: no jobs")
            if one_job:
                plan.job(str(config.job))
        except BookRLError as err:
            _usage(str(err))
        failed_path(config.plan).unlink(missing_ok=True)

    def _end(self, config: DictConfig) -> None:
        failed = failed_path(config.plan)
        if failed.is_file():
            lines = failed.read_text().splitlines()
            for line in lines:
                print(line, file=sys.stderr)
            sys.exit(1)

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        self._start(config, one_job=True)

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        self._start(config, one_job=False)

    def on_run_end(self, config: DictConfig, **kwargs) -> None:
        self._end(config)

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        self._end(config)
