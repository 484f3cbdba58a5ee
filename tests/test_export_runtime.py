"""Facts about the deployment path: the exported TorchScript policy and the runtime compute exactly
what the simulated task computes (policy action, fused command, release script, nominal), also for
a policy of env.observation.book_pose=from_tcp, to which the runtime gives no book pose at all."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

import bookrl.insertion as insertion_mod
from bookrl import checkpoint as ckpt
from bookrl.errors import BookRLError
from bookrl.exporting.export import export
from bookrl.exporting.meta import build_meta
from bookrl.factory import make_env, make_task
from bookrl.policy import make_actor, obs_normaliser
from bookrl.runtime import GRIPPER_COMMANDS, ResidualRuntime, RobotState, grasp_transform
from bookrl.scenario import sample_scenarios
from bookrl.task.slot_frame import quat_to_rot
from tests.conftest import make_cfg

SMALL = ["env.num_envs=2", "env.num_workers=0"]
# the shipped deployment policies' metas predate the release ceiling and the release at rest: the sim runs as they do
AS_SHIPPED = ["env.control.release_ceiling.enabled=false", "env.control.release_at_rest=false"]
# overrides per variant; "gated": from_tcp deployed with the forward gate (env.control.forward_gate)
BOOK_POSE = {
    "late": [],
    "eager": [],
    "from_tcp": ["env.observation.book_pose=from_tcp"],
    "gated": ["env.observation.book_pose=from_tcp", "env.control.forward_gate=true"],
}


def _pose(pos, rot):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rot, pos
    return T


def robot_states(task, book: bool = True):
    """What a real robot has, per scene: world poses of book (book=False: none, the from_tcp robot) and tool,
    the perceived slot pose, opening, size."""
    L = task.L
    book_rot = quat_to_rot(task.state[:, L.book_quat])
    opening = task.opening()
    return [
        RobotState.from_world(
            _pose(task.state[i, L.book_pos], book_rot[i]) if book else None,
            _pose(task.tcp_pos[i], task.tcp_rot[i]),
            _pose(task.est_origin[i], task.est_rot[i]),
            opening[i],
            task.book_size[i],
        )
        for i in range(task.n)
    ]


def grasp_calibrations(task):
    """Per scene, the book's pose in the TCP frame from the scene as placed (what the hand-off calibration gives)."""
    book_rot = quat_to_rot(task.state[:, task.L.book_quat])
    return [
        grasp_transform(_pose(task.state[i, task.L.book_pos], book_rot[i]), _pose(task.tcp_pos[i], task.tcp_rot[i]))
        for i in range(task.n)
    ]


class SimRecorder:
    """Captures the increment, gripper command and phase InsertionTask.step really commands."""

    def __init__(self, task, monkeypatch):
        self.task, self.log = task, []
        orig_inc, orig_step = insertion_mod.apply_increment, task.pool.step

        def inc(tgt_pos, tgt_rot, delta_m, d_yaw, d_pitch, frame_rot):
            self.log.append(
                {"delta": np.concatenate([delta_m, d_yaw[:, None], d_pitch[:, None]], 1).copy(), "phase": task.phase.copy()}
            )
            return orig_inc(tgt_pos, tgt_rot, delta_m, d_yaw, d_pitch, frame_rot)

        def pool_step(q_cmd, grip, n_sub, *args, **kwargs):
            self.log[-1]["grip"] = np.asarray(grip).copy()
            return orig_step(q_cmd, grip, n_sub, *args, **kwargs)

        monkeypatch.setattr(insertion_mod, "apply_increment", inc)
        monkeypatch.setattr(task.pool, "step", pool_step)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A checkpoint in bookrl.train's format (random non-zero residual head, statistics from real rollouts), exported."""
    root = tmp_path_factory.mktemp("export")
    torch.manual_seed(3)
    cfg = make_cfg("+experiment=residual", *SMALL)
    env = TransformedEnv(make_env(cfg), obs_normaliser(10.0))
    try:
        actor = make_actor(env.action_spec, last_layer_gain=1.0)
        env.rollout(30, actor, break_when_any_done=False)
        norm_state = env.transform.state_dict()
    finally:
        env.close()
    meta = {"mode": "residual", "obs_dim": 12, "act_dim": 6, "hidden": [256, 256], "obs_clip": 10.0, "robot": "panda"}
    base = {"obs_norm": norm_state, "frames": 60, "meta": meta, "config": OmegaConf.to_container(cfg, resolve=True)}
    out = {}
    # "late": the policy rarely asks for release; "eager": a release bias so the policy releases early and the
    # scripted sequence and the post-release phase run within the test; "from_tcp": eager, trained (its saved
    # config says) with env.observation.book_pose=from_tcp.
    # "gated": from_tcp, trained without the forward gate and exported (deployed) with it.
    for name, bias in (("late", -3.0), ("eager", 0.8), ("from_tcp", 0.8), ("gated", 0.8)):
        sd = {k: v.clone() for k, v in actor.state_dict().items()}
        last_bias = [k for k in sd if k.endswith("bias")][-1]
        sd[last_bias][5] = bias
        trained = BOOK_POSE[name][:1]
        config = OmegaConf.to_container(make_cfg("+experiment=residual", *SMALL, *trained), resolve=True)
        path = ckpt.save(root / f"{name}.pt", {"actor": sd, **base, "config": config})
        export(make_cfg("+experiment=residual", f"checkpoint={path}", *BOOK_POSE[name][1:]), root / name)
        out[name] = (path, root / name)
    return cfg, out


def test_export_writes_the_policy_and_meta_with_mode_rates_units_release_and_normalisation(exported):
    _, out = exported
    meta = json.loads((out["late"][1] / "policy_meta.json").read_text())
    assert meta["controller_mode"] == "residual" and meta["robot"] == "panda" and meta["frames_trained"] == 60
    assert meta["action"]["release_threshold"] == 0.5 and meta["rates"] == {"control_hz": 60, "physics_hz": 240}
    np.testing.assert_allclose(meta["action"]["unit"][:3], [0.002, 0.001, 0.0015])
    assert meta["release"]["open_steps"] == 9 and meta["release"]["retreat_steps"] == 15
    assert len(meta["normalisation"]["mean"]) == 12 and min(meta["normalisation"]["std"]) >= np.float32(1e-4)
    assert (out["late"][1] / "policy.pt").exists()
    # The book pose of training travels with the policy.
    assert meta["observation"]["book_pose"] == "true"
    gated = json.loads((out["gated"][1] / "policy_meta.json").read_text())["action"]
    assert gated["forward_gate"] is True and meta["action"]["forward_gate"] is False
    assert json.loads((out["from_tcp"][1] / "policy_meta.json").read_text())["observation"]["book_pose"] == "from_tcp"


SHIPPED_DEPLOYMENT = "deployment_xarm7_f508k"  # policies/: the deployment policy, run with +experiment=deployment
SHIPPED_MARGIN = "deployment_margin_xarm7_ft508k"  # policies/: it fine-tuned under +experiment=deployment_margin
# The variants that run a shipped policy: variant -> (the experiment it runs under, the policy in policies/)
DEPLOYED = {
    "shipped": ("deployment", SHIPPED_DEPLOYMENT),
    "margin": ("deployment_margin", SHIPPED_DEPLOYMENT),
    "margin_shipped": ("deployment_margin", SHIPPED_MARGIN),
}
# control steps compared (default 70); at 20 Hz the shipped policies release after ~4 s
SIM_STEPS = dict.fromkeys(DEPLOYED, 110)


@pytest.mark.parametrize("variant", ["late", "eager", "from_tcp", "gated", *DEPLOYED])
def test_exported_policy_and_runtime_match_the_sim(exported, variant, monkeypatch, tmp_path):
    """ "shipped": the deployment policy as shipped (policies/, its export written by tools/ship_policy.py), in its
    own conditions: xArm7, 20 Hz, movable neighbours, varied books, from_tcp, the forward gate. "margin": the same
    policy exported and run under +experiment=deployment_margin (a settled grasp, which the runtime gets as its grasp
    calibration; a 5 mm hover; the paper's fusion; the stuck release and the release floor). "margin_shipped": the
    policy fine-tuned under those conditions, as shipped."""
    _, out = exported
    if variant in DEPLOYED:
        experiment, name = DEPLOYED[variant]
        cfg = make_cfg(f"+experiment={experiment}", *SMALL, *([] if variant == "margin" else AS_SHIPPED))
        policies = Path(__file__).resolve().parents[1] / "policies"
        path, folder = policies / f"{name}.pt", policies / name
        if variant == "margin":  # exported where it runs, not where it trained
            folder = tmp_path / "margin"
            export(make_cfg(f"+experiment={experiment}", f"checkpoint={path}"), folder)
        meta = json.loads((folder / "policy_meta.json").read_text())
        assert meta["action"]["forward_gate"] is (variant == "shipped")
        assert meta["action"].get("release_floor", False) is (variant != "shipped")  # taken from where it runs
        assert meta["nominal"]["hover_m"] == cfg.env.grasp.hover_m
    else:
        cfg = make_cfg("+experiment=residual", *SMALL, *BOOK_POSE[variant])
        path, folder = out[variant]
    from_tcp = variant in ("from_tcp", "gated", *DEPLOYED)
    steps = SIM_STEPS.get(variant, 70)
    data = ckpt.load(path)
    env = make_env(cfg)
    task = env.task
    # Two different books (env.book.ranges): the runtime must seat each by its own size.
    rows = sample_scenarios(cfg.env, 11, 2, 0.003, 1.0, "broad", 7, random_book=True)
    env.set_scenarios(rows)
    actor, norm = ckpt.restore_policy(data, env.action_spec)
    tenv = TransformedEnv(env, norm)
    scripted = torch.jit.load(str(folder / "policy.pt"))
    runtimes = [ResidualRuntime.load(folder / "policy.pt", folder / "policy_meta.json") for _ in range(task.n)]
    nominal_rt = [ResidualRuntime.nominal_only(folder / "policy_meta.json") for _ in range(task.n)]
    rec = SimRecorder(task, monkeypatch)
    compared, phases = 0, set()
    try:
        td = tenv.reset()
        for rt, nrt, grasp in zip(runtimes, nominal_rt, grasp_calibrations(task)):
            assert rt.book_pose == nrt.book_pose == ("from_tcp" if from_tcp else "true")
            rt.reset(book_in_tcp=grasp)
            nrt.reset(book_in_tcp=grasp)
        for _ in range(steps):
            raw = torch.as_tensor(task.observe(), dtype=torch.float32)
            states = robot_states(task, book=not from_tcp)
            sim_nominal = task.nominal()
            with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
                td = actor(td)
                exp = scripted(raw)
            torch.testing.assert_close(exp, td["action"], rtol=0, atol=1e-5)
            for i, s in enumerate(states):  # the runtime's observation is the env's (before normalisation)
                np.testing.assert_allclose(
                    runtimes[i].observe(runtimes[i].task_state(s), s.opening, runtimes[i].seat_depth(s))[0],
                    raw[i].double(),
                    rtol=0,
                    atol=1e-6,
                )
            for i, rt in enumerate(nominal_rt):  # same phase as the sim scene: compare the nominal law itself
                rt.phase, rt.phase_timer = float(task.phase[i]), int(task.ctrl.timer[i])
            cmds = [rt.step(s) for rt, s in zip(runtimes, states)]
            nom = [rt.step(s) for rt, s in zip(nominal_rt, states)]
            td = tenv.step(td)
            sim = rec.log[-1]
            for i, c in enumerate(cmds):
                # float32 network: a batch of 1 (runtime) and of 2 (sim) may round differently in the last bit
                np.testing.assert_allclose(c.delta, sim["delta"][i], rtol=0, atol=1e-5 * task.ctrl.spec.unit.max())
                assert c.phase == sim["phase"][i] and c.gripper == GRIPPER_COMMANDS[int(sim["grip"][i])]
                # nominal-only runtime = bookrl.control.nominal (InsertionTask.nominal) on the same state
                np.testing.assert_allclose(nom[i].action, sim_nominal[i], rtol=0, atol=1e-12)
                phases.add(c.phase)
            compared += 1
            td = step_mdp(td)  # no reset: a finished scene keeps being commanded, by the sim and the runtime alike
    finally:
        tenv.close()
    assert compared == steps
    if variant != "late":
        assert phases == {0.0, 0.5, 1.0}, phases


@pytest.mark.parametrize("book_pose", ["true", "from_tcp"])
def test_nominal_runtime_reproduces_a_whole_nominal_episode(tmp_path, monkeypatch, book_pose):
    """Nominal mode, easy conditions: every command of the episode (approach, release script, seating) matches;
    with from_tcp the runtime has the TCP and the grasp calibration only, never a book pose."""
    cfg = make_cfg("+experiment=nominal", *SMALL, f"env.observation.book_pose={book_pose}")
    meta = build_meta(OmegaConf.to_container(cfg, resolve=True), "nominal")
    assert meta["observation"]["book_pose"] == book_pose
    task = make_task(cfg)
    rows = sample_scenarios(cfg.env, 7, 2, 0.005, 0.0, "broad", 7)
    rec = SimRecorder(task, monkeypatch)
    rts = [ResidualRuntime.nominal_only(meta) for _ in range(task.n)]
    seen_release = [False] * task.n
    success = np.zeros(task.n, bool)
    try:
        task.reset(None, rows)
        for rt, grasp in zip(rts, grasp_calibrations(task)):
            rt.reset(book_in_tcp=grasp)
        done = np.zeros(task.n, bool)
        for _ in range(task.max_steps):
            states = robot_states(task, book=book_pose == "true")
            cmds = [rt.step(s) for rt, s in zip(rts, states)]
            _, _, _, term, trunc, info = task.step(np.zeros((task.n, 6)))
            sim = rec.log[-1]
            for i in np.flatnonzero(~done):
                c = cmds[i]
                np.testing.assert_allclose(c.delta, sim["delta"][i], rtol=0, atol=1e-12)
                assert c.phase == sim["phase"][i] and c.gripper == GRIPPER_COMMANDS[int(sim["grip"][i])]
                seen_release[i] |= c.release_request
            success |= info["success"] & ~done
            done |= term | trunc
            if done.all():
                break
        assert success.all() and all(seen_release)
    finally:
        task.close()


def test_runtime_imports_no_simulator_or_hydra():
    code = (
        "import sys, bookrl.runtime; bad = [m for m in ('pybullet', 'hydra', 'omegaconf') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.slow
def test_export_refuses_a_bad_checkpoint_in_one_line(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"nope")
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "bookrl.export",
            f"checkpoint={bad}",
            f"export.out={tmp_path}",
            f"hydra.run.dir={tmp_path / 'run'}",
        ],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2 and res.stderr.strip().count("\n") == 0 and "corrupt" in res.stderr
    assert not (tmp_path / "policy.pt").exists()


def test_runtime_refuses_a_meta_without_policy_and_a_missing_policy_file(exported):
    _, out = exported
    folder = out["late"][1]
    with pytest.raises(BookRLError, match="needs a policy"):
        ResidualRuntime(folder / "policy_meta.json")
    with pytest.raises(BookRLError, match="not found"):
        ResidualRuntime.load(folder / "missing.pt", folder / "policy_meta.json")


def test_runtime_needs_the_grasp_for_from_tcp_and_a_book_pose_otherwise():
    cfg = make_cfg("+experiment=nominal", *SMALL)
    task = make_task(cfg)
    try:
        task.reset(None, sample_scenarios(cfg.env, 7, 2, 0.005, 0.0, "broad", 7))
        no_book = robot_states(task, book=False)[0]
    finally:
        task.close()
    container = OmegaConf.to_container(cfg, resolve=True)
    with pytest.raises(BookRLError, match="no book pose; book_pose true needs one"):
        ResidualRuntime.nominal_only(build_meta(container, "nominal")).step(no_book)
    container["env"]["observation"]["book_pose"] = "from_tcp"
    rt = ResidualRuntime.nominal_only(build_meta(container, "nominal"))
    with pytest.raises(BookRLError, match=r"reset\(book_in_tcp=T\) with the grasp transform first"):
        rt.step(no_book)
    meta = build_meta(container, "nominal")
    meta["observation"]["book_pose"] = "tracker"
    with pytest.raises(BookRLError, match="^policy meta observation.book_pose='tracker' not allowed; allowed: true, from_tcp$"):
        ResidualRuntime.nominal_only(meta)
    del meta["observation"]["book_pose"]  # a meta written before the key: the true pose
    assert ResidualRuntime.nominal_only(meta).book_pose == "true"


@pytest.mark.slow
def test_a_policy_is_evaluated_with_the_book_pose_it_was_trained_with(exported, tmp_path):
    from bookrl.protocols.runs import plan_runs

    _, out = exported
    for name, trained, other in (("late", "true", "from_tcp"), ("from_tcp", "from_tcp", "true")):
        path = str(out[name][0])
        want = (
            f"checkpoint '{path}' was trained with env.observation.book_pose={trained}, not {other}; "
            f"use env.observation.book_pose={trained}"
        )
        with pytest.raises(BookRLError) as err:
            ckpt.load_policy(path, make_cfg("+experiment=residual", f"env.observation.book_pose={other}"), None)
        assert str(err.value) == want
        with pytest.raises(BookRLError, match="was trained with"):  # protocols check every checkpoint before any run
            plan_runs([{"controller": "residual", "checkpoints": [path]}], other)
        assert plan_runs([{"controller": "residual", "checkpoints": [path]}], trained)[0]["checkpoint"] == path
    # Resuming a run with another book pose would mix two observations in one policy.
    from bookrl.resume import resume_state

    path = str(out["from_tcp"][0])
    with pytest.raises(BookRLError, match="was trained with env.observation.book_pose=from_tcp, not true"):
        resume_state(make_cfg("+experiment=residual", f"resume={path}"), tmp_path / "last.pt", "residual")
    cfg = make_cfg("+experiment=residual", f"resume={path}", "env.observation.book_pose=from_tcp")
    # with its own book pose it passes that check; this policy-only checkpoint then has nothing to resume from
    with pytest.raises(BookRLError, match="has no critic, optim, rng, sample_counter: a policy can be evaluated from it"):
        resume_state(cfg, tmp_path / "last.pt", "residual")
    # The command: one error line, exit code 2, no traceback (pybullet prints its build banner on import).
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "bookrl.evaluate",
            "+experiment=residual",
            f"checkpoint={out['from_tcp'][0]}",
            "eval.n=1",
            *SMALL,
            f"hydra.run.dir={tmp_path}",
        ],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("error: checkpoint") and "was trained with env.observation.book_pose=from_tcp, not true" in last


def test_a_policy_trained_with_the_forward_gate_is_refused_without_it_and_the_reverse_is_allowed(exported, tmp_path):
    from bookrl.protocols.runs import plan_runs
    from bookrl.resume import resume_state

    _, out = exported
    data = ckpt.load(out["from_tcp"][0])  # trained with the paper's fusion
    data["config"]["env"]["control"]["forward_gate"] = True
    gated = str(ckpt.save(tmp_path / "trained_gated.pt", data))
    pose = "env.observation.book_pose=from_tcp"
    want = (
        f"checkpoint '{gated}' was trained with env.control.forward_gate=true, not false; "
        "use env.control.forward_gate=true (+experiment=deployment sets it)"
    )
    off = make_cfg("+experiment=residual", pose, f"checkpoint={gated}", f"resume={gated}")
    for refuse in (
        lambda: ckpt.checked_policy(gated, off),
        lambda: plan_runs([{"controller": "residual", "checkpoints": [gated]}], "from_tcp", False),
        lambda: export(off, tmp_path / "off"),
        lambda: resume_state(off, tmp_path / "last.pt", "residual"),
    ):
        with pytest.raises(BookRLError) as err:
            refuse()
        assert str(err.value) == want
    assert not (tmp_path / "off").exists()
    on = make_cfg("+experiment=residual", pose, f"checkpoint={gated}", "env.control.forward_gate=true")
    assert ckpt.checked_policy(gated, on)["frames"] == 60
    assert plan_runs([{"controller": "residual", "checkpoints": [gated]}], "from_tcp", True)[0]["checkpoint"] == gated
    export(on, tmp_path / "on")
    assert json.loads((tmp_path / "on" / "policy_meta.json").read_text())["action"]["forward_gate"] is True
    # The reverse: a policy trained with the paper's fusion runs gated (the "gated" export above) or not.
    ungated = str(out["from_tcp"][0])
    assert ckpt.checked_policy(ungated, make_cfg("+experiment=residual", pose, "env.control.forward_gate=true"))
    assert plan_runs([{"controller": "residual", "checkpoints": [ungated]}], "from_tcp", False)[0]["checkpoint"] == ungated


def test_evaluation_refuses_a_mismatched_checkpoint_before_building_any_scene(exported, monkeypatch):
    import bookrl.factory as factory
    from bookrl.episodes import run_controller

    def no_scenes(*args, **kwargs):
        raise AssertionError("scenes were built before the checkpoint was checked")

    monkeypatch.setattr(factory, "make_env", no_scenes)
    cfg = make_cfg("+experiment=residual", f"checkpoint={exported[1]['from_tcp'][0]}", *SMALL)
    rows = sample_scenarios(cfg.env, 0, 1, 0.003, 1.0, "broad", 7)
    with pytest.raises(BookRLError, match="was trained with env.observation.book_pose=from_tcp, not true"):
        run_controller(cfg, rows, 1)


def test_the_nominal_hover_of_where_the_policy_runs_travels_with_the_export(exported, tmp_path):
    _, out = exported
    path = out["late"][0]
    trained = json.loads((out["late"][1] / "policy_meta.json").read_text())["nominal"]["hover_m"]
    export(make_cfg("+experiment=residual", f"checkpoint={path}", "env.grasp.hover_m=0.005"), tmp_path / "h5")
    assert trained == make_cfg().env.grasp.hover_m  # exported where it was trained: its own hover
    assert json.loads((tmp_path / "h5" / "policy_meta.json").read_text())["nominal"]["hover_m"] == 0.005
