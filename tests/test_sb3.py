"""Facts about train.learner=sb3: Stable-Baselines3's PPO on bookrl's task, settings, logs and checkpoints, its
checkpoints read by bookrl's evaluation and export, its deterministic action SB3's own."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from bookrl import checkpoint as ckpt
from bookrl.errors import BookRLError
from bookrl.learners import train
from bookrl.ppo import PPO_DIAGNOSTICS
from bookrl.task.reward import TERMS
from bookrl.task.success import FAILURE_MODES
from tests.conftest import make_cfg

TINY = ["train=tiny", "env.num_workers=0", "logger=csv", "train.learner=sb3"]
SHORT = [*TINY, "env.episode_s=0.5"]  # 30-step episodes: every scene finishes several in a tiny run (rollout/*)
SMALL = [*TINY, "train.num_envs=4"]  # a 4-scene task: 4 x 16 = 64 transitions per batch, one 64-minibatch


def _scalar_names(run: Path) -> set[str]:
    root = run / "logs" / "scalars"
    return {p.relative_to(root).with_suffix("").as_posix() for p in root.rglob("*.csv")}


def _steps(run: Path, name: str) -> list[int]:
    lines = (run / "logs" / "scalars" / f"{name}.csv").read_text().split()
    return [int(float(line.split(",")[0])) for line in lines]


def _small_run(tmp_path: Path, *overrides):
    """bookrl.sb3.learner.build_run on a fresh 4-scene task (no training): SB3's model on its normalised VecEnv."""
    from bookrl.factory import make_task
    from bookrl.sb3.learner import build_run
    from bookrl.training import train_sizes

    cfg = make_cfg("+experiment=residual", *SMALL, *overrides)
    mode, sizes = train_sizes(cfg)
    task = make_task(cfg, num_envs=sizes.num_envs, contact_metrics=False)
    return cfg, build_run(cfg, tmp_path, task, mode, sizes, None, None)


@pytest.fixture(scope="module")
def sb3_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("sb3")
    cfg = make_cfg("+experiment=residual", *SHORT)
    return cfg, run, train(cfg, run)


@pytest.mark.slow
def test_a_tiny_sb3_run_writes_bookrl_checkpoints_logs_and_summary(sb3_run):
    cfg, run, path = sb3_run
    data = ckpt.load(path)
    assert path == run / "checkpoints" / "last.pt" and data["frames"] == 1024
    assert data["meta"]["learner"] == "sb3" and data["meta"]["action_squash"] == "clip"
    assert data["sb3"]["num_timesteps"] == 1024 and data["stage"] == "broad"  # train=tiny: broad from 512 frames
    assert (run / "checkpoints" / "frames_000000512.pt").exists()
    assert all(p.stat().st_size < 2_000_000 for p in (run / "checkpoints").iterdir())  # bookrl.manifest.MAX_FILE_BYTES
    # bookrl's actor layout, its residual head trained away from zero; SB3's value branch as the critic
    head = "module.0.module.0.4.weight"
    assert data["actor"][head].shape == (6, 256) and torch.any(data["actor"][head] != 0)
    assert sorted(data["critic"]) == sorted(
        f"{p}.{k}" for p in ("mlp_extractor.value_net.0", "mlp_extractor.value_net.2", "value_net") for k in ("weight", "bias")
    )
    assert data["obs_norm"]["running"]["mean"].dtype == torch.float64
    # the scalar names TorchRL's learner logs, every batch at its transition count
    names = _scalar_names(run)
    want = {f"ppo/{k}" for k in PPO_DIAGNOSTICS} | {f"reward/{k}" for k in (*TERMS, "total")}
    want |= {"rollout/success_trailing", "rollout/episodes_trailing"}  # (success_length: once an episode succeeds)
    want |= {f"rollout/failure_frac/{m}" for m in FAILURE_MODES[1:]}
    want |= {"perf/transitions_per_s", "perf/update_s", "perf/collect_s", "perf/collected_broad", "curriculum/broad"}
    want |= {"eval/success"}
    assert want <= names, sorted(want - names)
    assert _steps(run, "ppo/loss_objective") == list(range(128, 1025, 128))
    assert _steps(run, "eval/success") == [1024]
    summary = json.loads((run / "train_summary.json").read_text())
    assert summary["frames"] == 1024 and summary["frames_start"] == 0 and "rollout/success_trailing" in summary
    assert (run / "training_dynamics.png").stat().st_size > 0


@pytest.mark.slow
def test_its_checkpoint_is_evaluated_and_exported_by_bookrls_own_paths(sb3_run, tmp_path):
    from bookrl.evaluation import evaluate
    from bookrl.exporting.export import export
    from bookrl.exporting.frozen import reference_actions

    _, _, path = sb3_run
    ev = make_cfg(
        "+experiment=residual", f"checkpoint={path}", "eval.bank=controller_3mm", "eval.n=2", "env.num_envs=2",
        "env.num_workers=0", "eval.progress=false",
    )  # fmt: skip
    summary = evaluate(ev, tmp_path / "eval")
    assert summary["n"] == 2 and summary["policy_sha256"] == ckpt.identity(ckpt.load(path))
    meta = export(make_cfg("+experiment=residual", f"checkpoint={path}"), tmp_path / "export")
    assert meta["frames_trained"] == 1024 and len(meta["normalisation"]["std"]) == 12
    scripted = torch.jit.load(str(tmp_path / "export" / "policy.pt"))
    probe = torch.randn(64, 12, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        got = scripted(probe)
    want = reference_actions(ckpt.load(path), probe)
    assert float((got - want).abs().max()) <= 1e-6 and float(got.abs().max()) <= 1.0


@pytest.mark.slow
def test_resume_continues_an_sb3_run_from_its_frame_count(sb3_run, tmp_path):
    """resume=PATH, and the run dir's own last.pt (the same hydra.run.dir): the frame count, SB3's step count and the
    trailing episode window go on; each logged step appears once."""
    cfg, run, path = sb3_run
    first = ckpt.load(path)
    out = train(
        make_cfg("+experiment=residual", *SHORT, "train.total_frames=1152", "train.eval_n=0", f"resume={path}"), tmp_path / "a"
    )
    resumed = ckpt.load(out)
    assert resumed["frames"] == resumed["sb3"]["num_timesteps"] == 1152
    assert resumed["episode_window"][: len(first["episode_window"])] == first["episode_window"]
    same = tmp_path / "same"
    shutil.copytree(run, same)
    again = ckpt.load(train(make_cfg("+experiment=residual", *SHORT, "train.total_frames=1280", "train.eval_n=0"), same))
    assert again["frames"] == 1280 and again["sb3"]["n_updates"] == first["sb3"]["n_updates"] + 2 * 2  # 2 batches x 2 epochs
    assert _steps(same, "ppo/loss_objective") == list(range(128, 1281, 128))


@pytest.mark.slow
def test_init_from_starts_a_new_sb3_run_with_the_source_networks_and_statistics(sb3_run, tmp_path):
    """Frames count from 0; a near-zero learning rate keeps the actor and critic at the source's, and the observation
    statistics go on from the source's."""
    _, _, path = sb3_run
    source = ckpt.load(path)
    cfg = make_cfg(
        "+experiment=residual", *SHORT, "train.lr=1e-12", "train.total_frames=128", "train.eval_n=0", f"init_from={path}"
    )
    tuned = ckpt.load(train(cfg, tmp_path))
    assert tuned["frames"] == 128 and tuned["config"]["init_from"] == str(path)
    for part in ("actor", "critic"):
        for k, v in source[part].items():
            assert torch.allclose(tuned[part][k], v, atol=1e-6), (part, k)
    assert torch.any(source["actor"]["module.0.module.0.4.weight"] != 0)  # not a fresh (zero) head
    grown = tuned["obs_norm"]["running"]["count"] - source["obs_norm"]["running"]["count"]
    assert grown == pytest.approx(128 + 8)  # one batch and the first reset of its 8 scenes


@pytest.mark.slow
def test_sigterm_stops_an_sb3_run_after_its_batch_with_a_checkpoint(tmp_path):
    """The command dispatches on train.learner; SIGTERM stops between batches, writes last.pt and exits 0."""
    import signal
    import subprocess
    import sys
    import time

    cmd = [sys.executable, "-m", "bookrl.train", "+experiment=residual", *TINY, "train.total_frames=1000000",
           "train.checkpoint_every_frames=100000000", f"hydra.run.dir={tmp_path}"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    log, deadline = tmp_path / "logs" / "scalars" / "ppo" / "loss_objective.csv", time.time() + 120
    while not log.exists() and time.time() < deadline:  # at least one batch trained
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0
    data = ckpt.load(out.strip().splitlines()[-1])
    assert data["meta"]["learner"] == "sb3" and 0 < data["frames"] < 1000000 and data["frames"] % 128 == 0


@pytest.mark.parametrize("squash", [False, True])
def test_the_checkpoints_deterministic_action_through_bookrls_evaluation_is_sb3s_predict(tmp_path, squash):
    """A policy with random weights (so the squash matters: many means outside [-1, 1]) and VecNormalize statistics
    from real steps: checkpoint -> bookrl.checkpoint.policy_from + its normaliser on the env, against SB3's
    model.predict(deterministic=True) on VecNormalize's normalisation of the same raw observations."""
    from torchrl.envs import TransformedEnv
    from torchrl.envs.utils import step_mdp

    from bookrl.env import BookInsertionEnv

    cfg, run = _small_run(tmp_path, f"train.sb3.squash={str(squash).lower()}")
    venv, model, task = run.venv, run.model, run.task
    try:
        venv.reset()
        rng = np.random.default_rng(0)
        for _ in range(12):  # statistics of real observations
            venv.step(rng.uniform(-1, 1, (4, 6)).astype(np.float32))
        gen = torch.Generator().manual_seed(0)
        with torch.no_grad():
            for layer in [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [
                model.policy.action_net
            ]:
                layer.weight.copy_(torch.randn(layer.weight.shape, generator=gen) * math.sqrt(2.0 / layer.weight.shape[1]))
                layer.bias.copy_(torch.randn(layer.bias.shape, generator=gen) * 0.3)
        data = ckpt.load(run.save(tmp_path / "c.pt"))
        assert data["meta"]["action_squash"] == ("tanh" if squash else "clip")
        base = BookInsertionEnv(task)  # the same scenes (closed with venv)
        act, norm = ckpt.policy_from(data, base)
        env = TransformedEnv(base, norm)
        td, diffs, saturated = env.reset(), [], 0
        for _ in range(6):
            raw = task.observe().astype(np.float32)
            ours = act(td)["action"].numpy()
            theirs, _ = model.predict(venv.normalize_obs(raw), deterministic=True)
            diffs.append(float(np.abs(ours - theirs).max()))
            saturated += int(np.sum(np.abs(theirs) >= 1.0))
            td = step_mdp(env.step(td))
    finally:
        venv.close()
    assert max(diffs) <= 1e-6, diffs
    assert (saturated > 0) == (not squash)  # the clip is exercised (the tanh policy's actions stay inside (-1, 1) here)


def test_an_untrained_sb3_residual_is_exactly_the_nominal(tmp_path):
    """train.last_layer_gain=0: SB3's deterministic action and the converted checkpoint's are exactly zero, the
    nominal controller's input; the exploration std starts as bookrl's actor's (init_std, init_std_release)."""
    from torchrl.envs import TransformedEnv

    from bookrl.env import BookInsertionEnv

    cfg, run = _small_run(tmp_path)
    try:
        obs = run.venv.reset()
        theirs, _ = run.model.predict(obs, deterministic=True)
        data = ckpt.load(run.save(tmp_path / "c.pt"))
        base = BookInsertionEnv(run.task)
        act, norm = ckpt.policy_from(data, base)
        ours = act(TransformedEnv(base, norm).reset())["action"]
        std = torch.exp(run.model.policy.log_std.detach())
    finally:
        run.venv.close()
    assert np.array_equal(theirs, np.zeros((4, 6), np.float32)) and torch.equal(ours, torch.zeros(4, 6))
    torch.testing.assert_close(std, torch.tensor([0.3] * 5 + [0.1]))


def test_sb3s_ppo_takes_the_train_settings(tmp_path):
    from torch import nn

    from bookrl.sb3.policy import ResidualPolicy, SquashedResidualPolicy

    cfg, run = _small_run(tmp_path, "train.sb3.squash=true")
    try:
        m, t = run.model, cfg.train
        assert type(m.policy) is SquashedResidualPolicy and issubclass(SquashedResidualPolicy, ResidualPolicy)
        assert (m.n_steps, m.n_envs, m.batch_size, m.n_epochs) == (16, 4, 64, 2)
        assert (m.learning_rate, m.gamma, m.gae_lambda, m.clip_range(1.0)) == (1e-4, 0.99, 0.95, 0.2)
        assert (m.ent_coef, m.vf_coef, m.max_grad_norm, m.clip_range_vf, m.normalize_advantage) == (0.003, 1.0, 1.0, None, True)
        assert m.policy.optimizer.defaults["eps"] == float(t.adam_eps) and m.policy.optimizer.defaults["lr"] == 1e-4
        widths = [(x.in_features, x.out_features) for x in m.policy.mlp_extractor.policy_net if isinstance(x, nn.Linear)]
        assert widths == [(12, 256), (256, 256)] and m.policy.action_net.out_features == 6
        assert isinstance(m.policy.mlp_extractor.policy_net[1], nn.ReLU)
        assert (run.venv.norm_obs, run.venv.norm_reward, run.venv.clip_obs) == (True, False, 10.0)
    finally:
        run.venv.close()


def test_a_checkpoint_of_the_other_learner_is_refused_in_one_line(tmp_path):
    """An sb3 checkpoint given to the torchrl learner (resume or init_from), and a torchrl one to the sb3 learner."""
    from bookrl.resume import init_state, resume_state

    _, run = _small_run(tmp_path)
    try:
        sb3_path = run.save(tmp_path / "sb3.pt")
    finally:
        run.venv.close()
    data = ckpt.load(sb3_path)
    data["meta"] = {**data["meta"], "learner": "torchrl", "action_squash": "tanh"}
    torchrl_path = ckpt.save(tmp_path / "torchrl.pt", data)
    base = ["+experiment=residual", "train=tiny", "env.num_workers=0"]
    cases = [
        (make_cfg(*base, f"resume={sb3_path}"), sb3_path, "sb3", "torchrl"),
        (make_cfg(*base, "train.learner=sb3", f"resume={torchrl_path}"), torchrl_path, "torchrl", "sb3"),
    ]
    for cfg, path, trained, used in cases:
        with pytest.raises(BookRLError) as err:
            resume_state(cfg, tmp_path / "none.pt", "residual")
        assert str(err.value) == (
            f"checkpoint '{path}' was written by train.learner={trained}, not {used}; "
            f"continue it with train.learner={trained}, or start a new run"
        )
    with pytest.raises(BookRLError, match="was written by train.learner=sb3, not torchrl"):
        init_state(make_cfg(*base, f"init_from={sb3_path}"), "residual")


@pytest.mark.parametrize(
    "override, message",
    [
        ("train.loss_critic_type=l1", "train.loss_critic_type=l1: train.learner=sb3's value loss is SB3's MSE"),
        ("train.precision=bf16", "train.precision=bf16 is the torchrl learner's"),
    ],
)
def test_a_setting_sb3_cannot_take_is_refused_before_any_scene_is_built(tmp_path, monkeypatch, override, message):
    from bookrl.sb3 import learner

    monkeypatch.setattr(learner, "make_task", lambda *a, **k: pytest.fail("make_task reached"))
    with pytest.raises(BookRLError, match=message):
        train(make_cfg("+experiment=residual", *TINY, override), tmp_path)


def test_the_vec_env_resets_ended_scenes_in_the_same_step_as_sb3_expects():
    """An episode cut by its time limit: done, TimeLimit.truncated, its last observation in terminal_observation and
    the new episode's first observation returned; the finished episode is kept for the logs."""
    from bookrl.factory import make_task
    from bookrl.sb3.vec_env import InsertionVecEnv

    cfg = make_cfg("+experiment=residual", "env.num_workers=0", "env.episode_s=0.1")  # 6 control steps
    venv = InsertionVecEnv(make_task(cfg, num_envs=2, contact_metrics=False))
    task, seen = venv.task, {}
    reset = task.reset

    def recording_reset(mask, rows):  # what the scenes were when the vec env reset them
        seen.update(obs=task.observe().astype(np.float32), slot=task.slot_index.copy(), mask=np.asarray(mask).copy())
        return reset(mask, rows)

    try:
        venv.reset()
        task.reset = recording_reset
        dones = [venv.step(np.zeros((2, 6), np.float32))[2].copy() for _ in range(5)]
        obs, reward, done, infos = venv.step(np.zeros((2, 6), np.float32))
        assert not np.any(dones) and done.all() and list(seen["mask"]) == [True, True]
        assert obs.dtype == np.float32 and reward.dtype == np.float32
        assert all(i["TimeLimit.truncated"] for i in infos)
        for k, info in enumerate(infos):
            assert np.array_equal(info["terminal_observation"], seen["obs"][k])
        assert np.array_equal(obs, task.observe().astype(np.float32))  # the new episodes' first observations
        success, mode, slots, length = venv.drain_episodes()
        assert list(length) == [6, 6] and list(slots) == list(seen["slot"]) and mode.dtype == np.int64
        assert len(venv.drain_episodes()[0]) == 0  # drained
        assert set(venv.drain_rewards()) == {*TERMS, "total"}
    finally:
        venv.close()


def test_sb3s_diagnostics_are_logged_as_the_quantities_torchrl_reports_under_those_names():
    from bookrl.sb3.logs import ppo_scalars

    got = ppo_scalars(
        {
            "train/policy_gradient_loss": -0.01,
            "train/value_loss": 2.0,
            "train/entropy_loss": -1.5,  # SB3: -mean(entropy)
            "train/approx_kl": 0.02,
            "train/clip_fraction": 0.1,
            "train/explained_variance": 0.5,
            "train/std": 0.3,
        },
        ent_coef=0.003,
        vf_coef=0.5,
    )
    assert got == pytest.approx(
        {
            "loss_objective": -0.01,
            "loss_critic": 1.0,  # the term added to the loss: vf_coef x MSE
            "loss_entropy": -0.0045,  # -entropy_coeff x entropy
            "entropy": 1.5,
            "kl_approx": 0.02,
            "clip_fraction": 0.1,
            "explained_variance": 0.5,
        }
    )
    assert set(got) == set(PPO_DIAGNOSTICS)


def test_episode_stats_from_arrays_are_those_of_a_batch_and_no_episode_trims_nothing():
    from tensordict import TensorDict

    from bookrl.run_monitor import EpisodeStats

    done = torch.tensor([[True], [False], [True]])
    nxt = {
        "done": done,
        "success": torch.tensor([[True], [False], [False]]),
        "failure_mode": torch.tensor([[0], [0], [2]]),
        "slot_index": torch.tensor([[1], [0], [3]]),
        "episode_steps": torch.tensor([[40], [9], [55]]),
    }
    batch = TensorDict({"next": TensorDict(nxt, batch_size=[3])}, batch_size=[3])
    a, b = EpisodeStats(100, 4), EpisodeStats(100, 4)
    assert a.add(50, batch) == 2
    assert b.add_episodes(50, np.array([True, False]), np.array([0, 2]), np.array([1, 3]), np.array([40, 55])) == 2
    assert list(a.episodes) == list(b.episodes) == [(50, True, 0, 1, 40), (50, False, 2, 3, 55)]
    assert b.add_episodes(500, *(np.zeros(0) for _ in range(4))) == 0 and len(b.episodes) == 2  # not trimmed
    assert b.add_episodes(500, np.array([True]), np.array([0]), np.array([0]), np.array([7])) == 1
    assert list(b.episodes) == [(500, True, 0, 0, 7)]


def test_sb3_is_imported_only_by_bookrl_sb3_which_only_the_learner_dispatch_imports_and_only_when_called():
    """No other module imports stable_baselines3, and bookrl.sb3 is imported inside bookrl.learners.train alone, so
    the torchrl learner, evaluation and export never load it (TorchRL-only installs and runs are unchanged)."""
    import ast

    from tests.test_layering import REPO, import_statements, imported, module_name

    offences, lazy = [], []
    for path in sorted((REPO / "bookrl").rglob("*.py")):
        this = module_name(path)
        if this.startswith("bookrl.sb3"):
            continue
        tree = ast.parse(path.read_text())
        top = {id(node) for node in tree.body}
        for node in import_statements(tree):
            names = imported(node, this)
            if any(n.split(".")[0] == "stable_baselines3" for n in names):
                offences.append(f"{this}:{node.lineno} imports stable_baselines3")
            if any(n == "bookrl.sb3" or n.startswith("bookrl.sb3.") for n in names):
                (offences if id(node) in top else lazy).append(f"{this}:{node.lineno}")
    assert not offences, offences
    assert [x.split(":")[0] for x in lazy] == ["bookrl.learners"]
