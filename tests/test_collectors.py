"""Training on several collectors (train.collector): the settings' refusals, the normalisation the collectors apply,
their disjoint scenario streams, and what a run leaves when it ends or when a collector dies (bookrl.collectors)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
import torch

from bookrl import checkpoint as ckpt
from bookrl.collector_processes import ROW_STRIDE, SceneFactory
from bookrl.collectors import check_collector
from bookrl.errors import BookRLError
from tests.conftest import make_cfg

REPO = Path(__file__).resolve().parents[1]
TINY = ["+experiment=residual", "train=tiny", "env.num_workers=0"]


def train_cfg(**collector):
    t = {"num_envs": 8, "learner": "torchrl", "collector": {"backend": "local", "num_collectors": 1, **collector}}
    return t


@pytest.mark.parametrize(
    "collector, learner, words",
    [
        ({"num_collectors": 2}, "torchrl", "needs collector processes"),
        ({"backend": "multiprocess", "num_collectors": 3}, "torchrl", "must be a multiple of"),
        ({"backend": "ray", "num_collectors": 2}, "sb3", "is the torchrl learner's"),
    ],
)
def test_collector_settings_that_cannot_run_are_refused_in_one_line(collector, learner, words):
    t = train_cfg(**collector)
    t["learner"] = learner
    with pytest.raises(BookRLError, match=words) as err:
        check_collector(t)
    assert "\n" not in str(err.value)


def test_the_command_refuses_an_unknown_backend_before_building_anything(capsys):
    from bookrl.config_schema import validate

    with pytest.raises(BookRLError, match=r"train.collector.backend='slurm' not allowed"):
        validate(make_cfg(*TINY, "train.collector.backend=slurm"))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_collectors_normalisation_equals_the_running_normaliser_at_the_same_statistics(dtype):
    from tensordict import TensorDict

    from bookrl.policy import OBS_KEY, AffineObsNorm, obs_normaliser

    gen = torch.Generator().manual_seed(0)
    norm = obs_normaliser(10.0, dtype)
    loc = torch.tensor([1.0, -2.0, 0.0, 3.0, 0.5, 1e3, -1.0, 0.0, 2.0, 0.1, 1.0, 7.0])
    spread = torch.tensor([1.0, 0.1, 2.0, 1e-4, 1.0, 50.0, 0.3, 1.0, 1.0, 1.0, 1e-6, 5.0])
    for _ in range(5):  # statistics from five batches of 64, as five collected batches would update them
        x = loc + spread * torch.randn(64, 12, generator=gen)
        td = TensorDict({OBS_KEY: x}, batch_size=[64])
        norm._step(td, td.clone())
    front = AffineObsNorm(10.0, dtype=dtype)
    front.set_from(norm[0])
    norm[0].freeze()
    x = loc + 20 * spread * torch.randn(256, 12, generator=gen)  # includes values the clip cuts
    td = TensorDict({OBS_KEY: x}, batch_size=[256])
    expected = norm._step(td.clone(), td.clone())[OBS_KEY]
    assert torch.equal(front(x), expected)
    assert front(x).dtype == expected.dtype == torch.float32
    assert front(x).abs().max() == 10.0


def test_each_collector_draws_its_own_rows_of_the_runs_seed_after_the_rows_drawn_before():
    cfg = make_cfg(*TINY, "seed=3")
    envs = [SceneFactory(cfg, j, 2, start_row=512, stage="broad")() for j in range(2)]
    try:
        for j, env in enumerate(envs):
            stream = env.task.stream
            assert (stream.seed, stream.counter, stream.stage) == (3, j * ROW_STRIDE + 512, "broad")
            rows = stream.next(2)
            assert rows["seed"].tolist() == [3, 3] and rows["index"].tolist() == [j * ROW_STRIDE + 512, j * ROW_STRIDE + 513]
    finally:
        for env in envs:
            env.close()
    states = []  # the exploration noise's generator in each collector: seeded from (seed, index, start row)
    for index, start in ((0, 512), (1, 512), (1, 512), (1, 1024)):
        SceneFactory(cfg, index, 2, start_row=start, stage="broad")().close()
        states.append(torch.get_rng_state())
    assert torch.equal(states[1], states[2])
    assert not torch.equal(states[0], states[1]) and not torch.equal(states[1], states[3])


# ------------------------------------------------------------------ whole runs (slow)


def descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def alive(procs) -> list[psutil.Process]:
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


def train_command(run_dir: Path, *overrides) -> list[str]:
    return [sys.executable, "-m", "bookrl.train", *TINY, f"hydra.run.dir={run_dir}", *overrides]


def run_killing_a_collector(run_dir: Path, overrides, is_collector, timeout=400):
    """The train command with a long budget; once its first periodic checkpoint is written, one collector process
    (the first descendant is_collector accepts) is killed. (completed process, {descendant seen: its name})"""
    proc = subprocess.Popen(
        train_command(run_dir, "train.total_frames=1000000", *overrides),
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen: dict[psutil.Process, str] = {}  # every descendant seen, with its name
    killed = None
    t0 = time.time()
    try:
        while killed is None and time.time() - t0 < timeout and proc.poll() is None:
            for p in descendants(proc.pid):
                if p not in seen:
                    try:
                        seen[p] = p.name()
                    except psutil.Error:
                        pass
            if any((run_dir / "checkpoints").glob("frames_*.pt")):  # the first periodic checkpoint
                targets = [p for p in alive(seen) if is_collector(p, proc.pid)]
                if targets:
                    killed = targets[0]
                    os.kill(killed.pid, signal.SIGKILL)
            time.sleep(0.5)
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, f"no collector process found to kill: {err[-2000:]}"
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err), seen


def assert_one_line_error_and_a_resumable_checkpoint(res, run_dir: Path, backend: str):
    assert res.returncode == 2, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    errors = [line for line in res.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and f"train.collector.backend={backend}: a collector failed" in errors[0], res.stderr[-3000:]
    data = ckpt.load(run_dir / "checkpoints" / "last.pt")  # its content hash checked
    assert data["frames"] >= 256 and data["frames"] % 128 == 0
    return int(data["frames"])


def is_collector_process(p: psutil.Process, train_pid: int) -> bool:
    """A MultiSyncCollector worker: a child of the training process (its scene workers are the collector's children)."""
    try:
        return p.ppid() == train_pid and "resource_tracker" not in " ".join(p.cmdline())
    except psutil.Error:
        return False


@pytest.mark.slow
def test_a_multiprocess_run_trains_to_its_budget_and_leaves_no_process(tmp_path):
    from bookrl.training import train

    cfg = make_cfg(*TINY, "train.collector.backend=multiprocess", "train.collector.num_collectors=2")
    before = descendants(os.getpid())
    path = train(cfg, tmp_path / "run")
    data = ckpt.load(path)
    assert data["frames"] == 1024
    assert data["stage"] == "broad"  # the curriculum switched (the collectors were restarted on the broad stage)
    time.sleep(1.0)
    # multiprocessing's resource tracker lives as long as this process (the subprocess tests see it end with theirs)
    left = [p for p in alive(descendants(os.getpid())) if p not in before and "resource_tracker" not in " ".join(p.cmdline())]
    assert left == [], [p.cmdline() for p in left]
    ev = subprocess.run(
        [sys.executable, "-m", "bookrl.evaluate", *TINY, f"checkpoint={path}", "eval.n=2", f"hydra.run.dir={tmp_path / 'ev'}"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert '"success_rate"' in ev.stdout.splitlines()[-1]


@pytest.mark.slow
def test_a_multiprocess_collector_that_dies_gives_one_line_a_resumable_checkpoint_and_no_process_left(tmp_path):
    run_dir = tmp_path / "run"
    # one scene worker per collector: the killed collector's worker must go too
    backend = ["train.collector.backend=multiprocess", "train.collector.num_collectors=2", "env.num_workers=1"]
    res, seen = run_killing_a_collector(run_dir, backend, is_collector_process)
    assert len(seen) >= 5  # 2 collectors, a scene worker each, the resource tracker
    frames = assert_one_line_error_and_a_resumable_checkpoint(res, run_dir, "multiprocess")
    time.sleep(2.0)
    assert alive(seen) == []
    again = subprocess.run(
        train_command(run_dir, f"train.total_frames={frames + 256}", *backend), cwd=REPO, capture_output=True, text=True
    )
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"resumed from {run_dir / 'checkpoints' / 'last.pt'} at {frames} frames" in again.stdout
    assert ckpt.load(run_dir / "checkpoints" / "last.pt")["frames"] == frames + 256


def is_ray_collector(p: psutil.Process, train_pid: int) -> bool:
    try:
        return p.name().startswith("ray::") and "Collector" in " ".join(p.cmdline())
    except psutil.Error:
        return False


@pytest.mark.slow
def test_a_ray_collector_that_dies_gives_one_line_a_resumable_checkpoint_and_no_ray_process_left(tmp_path):
    pytest.importorskip("ray")
    run_dir = tmp_path / "run"
    backend = ["train.collector.backend=ray", "train.collector.num_collectors=2", "train.curriculum.switch_frac=0"]
    res, seen = run_killing_a_collector(run_dir, backend, is_ray_collector)
    frames = assert_one_line_error_and_a_resumable_checkpoint(res, run_dir, "ray")
    assert "raylet" in seen.values()  # the local cluster the run started: its processes were the run's descendants
    deadline = time.time() + 30
    while alive(seen) and time.time() < deadline:
        time.sleep(1.0)
    assert alive(seen) == [], [seen[p] for p in alive(seen)]
    again = subprocess.run(
        train_command(run_dir, f"train.total_frames={frames + 256}", *backend), cwd=REPO, capture_output=True, text=True
    )
    assert again.returncode == 0, again.stderr[-3000:]
    assert ckpt.load(run_dir / "checkpoints" / "last.pt")["frames"] == frames + 256
