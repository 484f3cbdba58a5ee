"""Facts about training: the loop trains, checkpoints, resumes; normalisation and the untrained residual."""

from pathlib import Path

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from bookrl import checkpoint as ckpt
from bookrl.episodes import run_episodes
from bookrl.factory import make_env
from bookrl.policy import deterministic, make_actor, obs_normaliser
from bookrl.scenario import sample_scenarios
from bookrl.training import train
from tests.conftest import make_cfg

TINY = ["train=tiny", "env.num_workers=0", "logger=csv"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    run = tmp_path_factory.mktemp("run")
    cfg = make_cfg("+experiment=residual", *TINY)
    path = train(cfg, run)
    return cfg, run, path


@pytest.mark.slow
def test_tiny_run_writes_checkpoints_logs_and_figure_and_moves_the_residual_head(trained):
    cfg, run, path = trained
    data = ckpt.load(path)
    assert data["frames"] == 1024 and data["meta"]["mode"] == "residual"
    assert (run / "checkpoints" / "frames_000000512.pt").exists()
    assert (run / "logs" / "scalars" / "ppo" / "loss_objective.csv").exists()
    assert (run / "training_dynamics.png").stat().st_size > 0  # drawn from the run's own logs
    # the residual head's weights (zero at initialisation, train.last_layer_gain=0) moved, and every parameter is finite
    head = "module.0.module.0.4.weight"  # the mean MLP's last Linear (12-256-256-6)
    assert head in data["actor"], sorted(data["actor"])
    assert data["actor"][head].shape == (6, 256) and torch.any(data["actor"][head] != 0)
    assert all(torch.isfinite(v).all() for v in data["actor"].values())


@pytest.mark.slow
def test_resume_continues_to_the_requested_frame_count(trained, tmp_path):
    cfg, run, path = trained
    cfg2 = make_cfg("+experiment=residual", *TINY, "train.total_frames=2048", f"resume={path}")
    out = train(cfg2, tmp_path)
    assert ckpt.load(out)["frames"] == 2048


@pytest.mark.slow
def test_a_resumed_run_keeps_its_trailing_episode_window(tmp_path):
    """Resume: the trailing statistics continue over the episodes before the checkpoint (not an empty window)."""
    short = [*TINY, "env.episode_s=0.5"]  # 30-step episodes: every scene finishes several in 128 steps
    first = ckpt.load(train(make_cfg("+experiment=residual", *short), tmp_path / "a"))
    window = first["episode_window"]
    assert len(window) >= 8 and all(len(e) == 5 for e in window)
    cfg2 = make_cfg(
        "+experiment=residual", *short, "train.total_frames=2048", f"resume={tmp_path / 'a' / 'checkpoints' / 'last.pt'}"
    )
    resumed = ckpt.load(train(cfg2, tmp_path / "b"))["episode_window"]
    assert resumed[: len(window)] == window and len(resumed) > len(window)
    assert min(e[0] for e in resumed[len(window) :]) > 1024  # the new episodes were finished after the resume


@pytest.mark.slow
def test_init_from_starts_a_new_run_with_the_source_networks(trained, tmp_path):
    """Fine-tuning: frames count from 0, the actor starts as the source's (a near-zero learning rate keeps it
    there; a fresh actor's residual head is exactly zero), and the source's book pose need not match."""
    cfg, run, path = trained
    source = ckpt.load(path)
    cfg2 = make_cfg("+experiment=residual", *TINY, "train.lr=1e-12", "env.observation.book_pose=from_tcp", f"init_from={path}")
    tuned = ckpt.load(train(cfg2, tmp_path))
    assert tuned["frames"] == 1024
    assert tuned["config"]["init_from"] == str(path)
    # results rows say so (the report labels it "fine-tuned"); the source itself was not fine-tuned
    assert ckpt.origin(tuned)["fine_tuned"] and not ckpt.origin(source)["fine_tuned"]
    head = "module.0.module.0.4.weight"
    assert torch.any(source["actor"][head] != 0)
    for k, v in source["actor"].items():
        assert torch.allclose(tuned["actor"][k], v, atol=1e-6), k


def test_init_from_another_controller_is_refused_before_any_scene_is_built(trained, tmp_path, monkeypatch):
    cfg, run, path = trained
    from bookrl import training
    from bookrl.errors import BookRLError

    monkeypatch.setattr(training, "make_env", lambda *a, **k: pytest.fail("make_env reached"))
    cfg2 = make_cfg("+experiment=ppo_only", *TINY, f"init_from={path}")
    with pytest.raises(BookRLError, match="trained as controller 'residual'"):
        train(cfg2, tmp_path)


def test_checkpoint_from_other_controller_is_refused(trained):
    cfg, run, path = trained
    from bookrl.errors import BookRLError

    with pytest.raises(BookRLError, match="trained as controller 'residual'"):
        ckpt.check_compatible(ckpt.load(path), path, "ppo_only")


def test_corrupt_checkpoint_is_refused(tmp_path):
    from bookrl.errors import BookRLError

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(BookRLError, match="corrupt"):
        ckpt.load(bad)


def test_restored_normalisation_gives_the_same_actions(trained):
    """Two independent restorations act identically on the same raw state; fresh statistics would not."""
    cfg, run, path = trained
    rows = sample_scenarios(cfg.env, 9, 4, 0.003, 1.0, "broad", 7)
    env = make_env(cfg, num_envs=4)
    try:
        actions = []
        for norm_source in ("checkpoint", "checkpoint", "fresh"):
            env.set_scenarios(rows)  # every reset below starts the same four conditions
            actor, norm = ckpt.restore_policy(ckpt.load(path), env.action_spec)
            if norm_source == "fresh":
                norm = obs_normaliser()
            tenv = TransformedEnv(env, norm)
            with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
                actions.append(actor(tenv.reset())["action"])
        torch.testing.assert_close(actions[0], actions[1], rtol=0, atol=0)
        assert not torch.allclose(actions[0], actions[2])
    finally:
        env.close()


@pytest.mark.slow
def test_untrained_residual_evaluates_exactly_like_nominal():
    cfg = make_cfg("+experiment=residual", "env.num_workers=0")
    rows = sample_scenarios(cfg.env, 5, 3, 0.003, 1.0, "broad", 7)
    env = make_env(cfg, num_envs=3)
    try:
        zeros = lambda td: td.set("action", torch.zeros(3, 6))  # noqa: E731
        nominal = run_episodes(env, zeros, rows)
        tenv = TransformedEnv(env, obs_normaliser())
        tenv.reset()
        learned = run_episodes(tenv, deterministic(make_actor(tenv.action_spec)), rows)
    finally:
        env.close()
    assert len(nominal) == len(learned) == 3
    for a, b in zip(nominal, learned):
        assert (a["success"], a["failure_mode"], a["steps"]) == (b["success"], b["failure_mode"], b["steps"])
        assert np.isclose(a["lead_depth_mm"], b["lead_depth_mm"], atol=1e-9)


@pytest.mark.slow
def test_sigterm_writes_a_checkpoint_and_exits_cleanly(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    cmd = [
        sys.executable,
        "-m",
        "bookrl.train",
        "+experiment=residual",
        *TINY,
        "train.total_frames=1000000",
        "train.checkpoint_every_frames=100000000",
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    deadline = time.time() + 120
    log = tmp_path / "logs" / "scalars" / "rollout" / "success_trailing.csv"
    while not log.exists() and time.time() < deadline:  # at least one batch trained
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0
    last = out.strip().splitlines()[-1]
    data = ckpt.load(last)
    assert 0 < data["frames"] < 1000000 and last.endswith("last.pt")


def test_a_second_signal_stops_at_once_in_one_line_and_a_duplicate_does_not(capsys, monkeypatch):
    """The first signal asks for a checkpoint after the batch. `timeout` signals its child and then its process
    group at once: that duplicate is the same request. A user's second Ctrl-C, later, gives up at once, as one
    line and exit 130."""
    import signal

    from bookrl.cli import EXIT_INTERRUPTED, run_main
    from bookrl.run_monitor import DUPLICATE_SIGNAL_S, StopFlag

    stop = StopFlag()
    try:
        stop._handle(signal.SIGINT, None)
        assert stop.stop
        stop._handle(signal.SIGINT, None)  # the duplicate: still a clean stop after the batch
        stop.first_at -= 2 * DUPLICATE_SIGNAL_S
        with pytest.raises(KeyboardInterrupt):
            stop._handle(signal.SIGINT, None)
    finally:
        stop.restore()

    def interrupted():
        raise KeyboardInterrupt

    interrupted.frozen_bank = False
    monkeypatch.setattr("sys.argv", ["bookrl.train"])
    with pytest.raises(SystemExit) as exit_:
        run_main(interrupted)
    assert exit_.value.code == EXIT_INTERRUPTED
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("interrupted") and not any("Traceback" in line for line in err)


@pytest.mark.parametrize(
    "backend, pattern", [("csv", "logs/scalars/train/success.csv"), ("tensorboard", "tb/events.out.tfevents.*")]
)
def test_each_logger_writes_the_scalars_into_the_run_dir(backend, pattern, tmp_path):
    from bookrl.loggers import make_logger

    logger = make_logger(make_cfg(f"logger={backend}"), tmp_path)
    for step in range(3):
        logger.log_scalar("train/success", 0.5 * step, step=step)
    if hasattr(logger, "experiment") and hasattr(logger.experiment, "flush"):
        logger.experiment.flush()
    assert list(tmp_path.glob(pattern)), sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))


def test_training_dynamics_command_draws_from_run_dirs_and_rejects_a_dir_without_logs(trained, tmp_path, capsys):
    from bookrl.analysis.figures import main

    _, run, _ = trained
    assert main([str(run), str(run), "--out", str(tmp_path)]) == 0  # two "seeds": mean +- SD
    assert (tmp_path / "training_dynamics.png").stat().st_size > 0
    assert main([str(tmp_path / "nothing")]) == 2
    assert capsys.readouterr().err.startswith("error: ")


@pytest.mark.slow
def test_a_run_evaluates_once_at_its_final_frame_count(tmp_path):
    """The periodic evaluation that falls on the last batch is the final one: it is not run again."""
    cfg = make_cfg("+experiment=residual", *TINY, "train.eval_every_frames=1024")
    train(cfg, tmp_path)
    rows = (tmp_path / "logs" / "scalars" / "eval" / "success.csv").read_text().split()
    assert [r.split(",")[0] for r in rows] == ["1024"]


@pytest.mark.slow
def test_a_parked_run_resumes_from_a_clean_dir_with_continuous_logs(trained, tmp_path):
    """park -> unpark into a new run dir -> resume -> park: two chunk records, each logged step once."""
    import csv
    import json

    from tools.park_run import park, unpark

    cfg, run, path = trained
    parked = tmp_path / "runs" / "tiny"
    park(run, parked)
    run2 = tmp_path / "run2"
    unpark(parked, run2)
    cfg2 = make_cfg("+experiment=residual", *TINY, "train.total_frames=2048")
    train(cfg2, run2)  # resumes from run2's own last.pt
    park(run2, parked)
    chunks = json.loads((parked / "chunks.json").read_text())
    assert [(c["frames_start"], c["frames"]) for c in chunks["chunks"]] == [(0, 1024), (1024, 2048)]
    assert chunks["total_wall_s"] == pytest.approx(sum(c["wall_s"] for c in chunks["chunks"]), abs=0.2)
    with (parked / "logs" / "scalars" / "ppo" / "loss_objective.csv").open() as fh:
        steps = [int(float(r[0])) for r in csv.reader(fh) if r]
    assert steps == sorted(set(steps)) and steps[0] <= 1024 < steps[-1] == 2048


def test_parking_keeps_the_periodic_checkpoints_asked_for_where_git_keeps_them(trained, tmp_path):
    import subprocess

    from bookrl.errors import BookRLError
    from tools.park_run import park

    cfg, run, path = trained
    parked = tmp_path / "runs" / "tiny"
    with pytest.raises(BookRLError, match="frames_000000999.pt"):  # a frame count with no checkpoint: nothing parked
        park(run, parked, keep=[512, 999])
    assert not parked.exists()
    park(run, parked, keep=[512])
    kept = parked / "kept" / "frames_000000512.pt"
    assert ckpt.load(kept)["frames"] == 512
    root = Path(__file__).resolve().parents[1]
    ignored = lambda rel: subprocess.run(["git", "check-ignore", "-q", "--no-index", rel], cwd=root).returncode == 0  # noqa: E731
    assert not ignored("runs/tiny/kept/frames_000000512.pt") and not ignored("runs/tiny/last.pt")
    assert ignored("runs/tiny/checkpoints/frames_000000512.pt")


def test_a_parked_run_shares_its_last_checkpoint_with_the_shipped_policy_and_unparks_from_it(trained, tmp_path, monkeypatch):
    """share: runs/NAME keeps no copy of a shipped checkpoint; unpark and a continued park read the shipped one."""
    import json

    import tools.park_run as park_run
    from bookrl.errors import BookRLError

    cfg, run, path = trained
    monkeypatch.setattr(park_run, "ROOT", tmp_path)
    parked = tmp_path / "runs" / "tiny"
    park_run.park(run, parked)
    shipped = tmp_path / "policies" / "tiny.pt"
    shipped.parent.mkdir()
    other = tmp_path / "policies" / "other.pt"
    other.write_bytes(b"not the checkpoint")
    with pytest.raises(BookRLError, match="not the same bytes"):
        park_run.share(parked, other)
    shipped.write_bytes((parked / "last.pt").read_bytes())
    park_run.share(parked, shipped)
    assert not (parked / "last.pt").exists()
    assert json.loads((parked / "chunks.json").read_text())[park_run.SHARED_KEY] == "policies/tiny.pt"
    run2 = tmp_path / "run2"
    park_run.unpark(parked, run2)
    assert (run2 / "checkpoints" / "last.pt").read_bytes() == shipped.read_bytes()


def test_parking_refuses_a_checkpoint_without_its_summary(trained, tmp_path):
    from bookrl.errors import BookRLError
    from tools.park_run import park

    cfg, run, path = trained
    bare = tmp_path / "bare"
    (bare / "checkpoints").mkdir(parents=True)
    (bare / "checkpoints" / "last.pt").write_bytes(path.read_bytes())
    with pytest.raises(BookRLError, match="train_summary.json not found"):
        park(bare, tmp_path / "runs" / "x")


@pytest.mark.slow
def test_every_update_runs_on_train_torch_threads_also_after_a_periodic_evaluation(tmp_path, monkeypatch):
    """A periodic evaluation builds an env, which sets one intra-op thread for IK; the updates after it keep
    train.torch_threads (they ran on one thread for the rest of the run before)."""
    import bookrl.training as training

    seen = []
    original = training.ppo_update

    def recording(run, batch):
        seen.append((run.frames, torch.get_num_threads()))
        return original(run, batch)

    monkeypatch.setattr(training, "ppo_update", recording)
    cfg = make_cfg("+experiment=residual", *TINY, "train.eval_every_frames=256", "train.torch_threads=2")
    train(cfg, tmp_path)
    assert [n for _, n in seen] == [2] * 8 and seen[-1][0] == 1024  # 8 batches of 128, evaluations at 256, 512, ...


def test_a_chunk_of_a_run_parked_at_its_budget_trains_nothing_and_a_busy_run_dir_is_refused(tmp_path, capsys):
    import json

    from tools import park_run

    dest = tmp_path / "runs" / "done"
    dest.mkdir(parents=True)
    (dest / "chunks.json").write_text(json.dumps({"chunks": [{"frames_start": 0, "frames": 1024}]}))
    overrides = ["+experiment=residual", *TINY]
    assert park_run.main(["train", str(dest), str(tmp_path / "run"), *overrides]) == 0
    assert "nothing to train" in capsys.readouterr().out and not (tmp_path / "run").exists()
    busy = tmp_path / "busy"
    (busy / "logs").mkdir(parents=True)
    with pytest.raises(SystemExit) as exit_:
        park_run.cli_guard(park_run.main)(["train", str(tmp_path / "runs" / "new"), str(busy), *overrides])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"run dir {busy} exists and is not empty" in err


@pytest.mark.slow
def test_a_stopped_chunk_is_parked_part_way_with_exit_3_and_the_next_chunk_finishes_the_run(tmp_path):
    """park_run.py train: SIGTERM is passed on, the training checkpoints, the run is parked short of its budget and
    the command exits 3; run again into a new run dir, it resumes from the parked checkpoint to the budget (exit 0)."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    root = Path(__file__).resolve().parents[1]
    dest, run1 = tmp_path / "runs" / "chunked", tmp_path / "run1"
    cmd = [sys.executable, "tools/park_run.py", "train", str(dest)]
    overrides = ["+experiment=residual", *TINY, "train.total_frames=8192"]
    env = {**os.environ, "PYTHONPATH": str(root)}
    first = subprocess.Popen([*cmd, str(run1), *overrides], cwd=root, env=env)
    deadline = time.monotonic() + 600
    while not (run1 / "checkpoints" / "frames_000000256.pt").exists():
        assert first.poll() is None and time.monotonic() < deadline, "the first chunk ended before it was stopped"
        time.sleep(0.2)
    first.send_signal(signal.SIGTERM)
    assert first.wait(timeout=600) == 3
    chunks = json.loads((dest / "chunks.json").read_text())["chunks"]
    assert len(chunks) == 1 and 256 <= chunks[0]["frames"] < 8192
    second = subprocess.run([*cmd, str(tmp_path / "run2"), *overrides], cwd=root, env=env, timeout=900)
    assert second.returncode == 0
    chunks = json.loads((dest / "chunks.json").read_text())["chunks"]
    assert [c["frames_start"] for c in chunks] == [0, chunks[0]["frames"]] and chunks[-1]["frames"] == 8192


def test_the_recorded_commit_is_dirty_for_changed_code_and_not_for_runs_or_policies(tmp_path):
    """A run parked into runs/ between two chunks (or a policy shipped) leaves the code as it was."""
    import subprocess

    from bookrl.run_dir import source_commit

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    for name in ("code.py", "runs/r/chunks.json", "policies/p.json"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("0\n")
    git("init", "-q")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "c")
    clean = source_commit(tmp_path / "runs")
    assert clean != "unknown" and not clean.endswith("-dirty")
    (tmp_path / "runs/r/chunks.json").write_text("1\n")
    (tmp_path / "policies/p.json").write_text("1\n")
    (tmp_path / "new.py").write_text("untracked\n")
    assert source_commit(tmp_path / "runs") == clean
    (tmp_path / "code.py").write_text("1\n")
    assert source_commit(tmp_path / "runs") == clean + "-dirty"
