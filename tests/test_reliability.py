"""Reliability: every bad value is one line before work starts, nothing hangs, no worker
outlives its parent, a bad bank cache heals itself, the env API checks its inputs."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from bookrl import banks
from bookrl import checkpoint as ckpt
from bookrl.errors import BookRLError
from tests.conftest import make_cfg

linux_only = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")


def error_lines(text: str) -> list[str]:
    return [line for line in text.strip().splitlines() if line.strip() and not line.startswith("pybullet build time")]


def run_cli(module, args, monkeypatch, capsys, tmp_path):
    """The command's real entry point (bookrl.cli.run_main + its Hydra main) in this process."""
    import importlib

    from bookrl.cli import run_main

    mod = importlib.import_module(module)
    monkeypatch.setattr(sys, "argv", [module, *args, f"hydra.run.dir={tmp_path}"])
    with pytest.raises(SystemExit) as exc:
        run_main(mod.main)
    return exc.value.code, error_lines(capsys.readouterr().err)


# ------------------------------------------------------------------ one line before any work

EVAL = ["+experiment=nominal", "eval.n=1", "env.num_envs=1", "env.num_workers=0", "eval.progress=false"]
EVAL_CASES = [
    (["env.book.randomize=no"], "env.book.randomize='no' not allowed; must be true or false"),
    (["env.book.randomize=1"], "env.book.randomize=1 not allowed; must be true or false"),
    (["eval.n=1.5"], "eval.n=1.5 not allowed; must be an integer"),
    (["eval.n=true"], "eval.n=true not allowed; must be an integer"),
    (["env.control_hz=60.5"], "env.control_hz=60.5 not allowed; must be an integer"),
    (["env.control_hz=abc"], "env.control_hz='abc' not allowed; must be an integer"),
    (["env.control_hz=7"], "env.control_hz=7 not allowed with env.physics_hz=240"),
    (["env.clearance_mm=abc"], "env.clearance_mm='abc' not allowed; must be a number"),
    (["env.episode_s=0"], "env.episode_s=0 not allowed"),
    (["env.episode_s=0.001"], "at least one control step"),
    (["seed=-1"], "seed=-1 not allowed; seeds are integers in [0, 2^32)"),
    (["seed=4294967296"], "seed=4294967296 not allowed"),
    (["env.num_envz=2"], "unknown key 'env.num_envz'; did you mean 'env.num_envs'?"),
    (["+env.foo=1"], "unknown key 'env.foo'"),
    (["eval.bank=nope"], "bank 'nope' not found"),
    (["eval.n=3000"], "bank 'controller_3mm' has 2000 conditions"),
    (["eval.policy=best"], "eval.policy='best' not allowed"),
    (["eval.release_action=stochastic"], "eval.release_action='stochastic' not allowed; allowed: deterministic, sampled"),
    (["env.book.ranges.depth_m=[0.2,0.1]"], "env.book.ranges.depth_m=[0.2, 0.1] not allowed"),
    (["env.narrow_factor=1.5"], "env.narrow_factor=1.5 not allowed; must be a fraction in [0, 1]"),
    (["env.shelf.floor_z_m=0.5"], "env.shelf.floor_z_m=0.5 not allowed; must be below the base board's bottom (z = 0.48 m)"),
    (["env.disturbance.topple_tilt_deg=0"], "env.disturbance.topple_tilt_deg=0 not allowed; allowed: 0 < topple_tilt_deg <= 90"),
    # a frozen bank fixes its conditions
    (
        ["env.clearance_mm=5"],
        "env.clearance_mm=5 conflicts with frozen bank 'controller_3mm' (eval.bank), which "
        "fixes clearance_mm=3; use eval.bank=clearance_5mm",
    ),
    (["env.perturbation_scale=1.5"], "fixes perturbation_scale=1; use eval.bank=perturbation_1p5"),
    (["env.book.randomize=true"], "fixes book_random=false; use eval.bank=books_3mm"),
    (["env.clearance_mm=3", "eval.bank=deploy_3p84mm"], "fixes clearance_mm=3.84"),
    (["env.perturbation.yaw_deg=5"], "env.perturbation.yaw_deg=5 conflicts with frozen bank 'controller_3mm'"),
    (["env.book.mass_kg=1.0"], "env.book.mass_kg=1 conflicts with frozen bank"),
    (["+protocol=robustness_clearance", "env.clearance_mm=2"], "conflicts with frozen bank 'clearance_1mm'"),
]


@pytest.mark.parametrize("args,needle", EVAL_CASES, ids=[" ".join(c[0]) for c in EVAL_CASES])
def test_evaluate_rejects_bad_values_in_one_line(args, needle, monkeypatch, capsys, tmp_path):
    module = "bookrl.protocol" if any(a.startswith("+protocol") for a in args) else "bookrl.evaluate"
    code, lines = run_cli(module, [*EVAL, *args], monkeypatch, capsys, tmp_path)
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("error: ") and needle in lines[0], lines[0]
    assert not list(tmp_path.glob("*.csv")) and not (tmp_path / "summary.json").exists()  # nothing ran


TRAIN = ["+experiment=residual", "train=tiny", "env.num_workers=0"]
TRAIN_CASES = [
    (["train.lr=-1"], "train.lr=-1 not allowed; must be > 0"),
    (["logger.backend=foo"], "logger.backend='foo' not allowed; allowed: csv, tensorboard, wandb"),
    (["train.checkpoint_every_frames=0"], "train.checkpoint_every_frames=0 not allowed"),
    (["train.curriculum.switch_frac=nan"], "train.curriculum.switch_frac=nan not allowed; must be a fraction in [0, 1]"),
    (
        ["train.total_frames=100"],
        "train.total_frames=100 not allowed; must be at least one batch (train.frames_per_batch = 8 x 16 = 128)",
    ),
    (["train.epochs=0"], "train.epochs=0 not allowed"),
    (["train.log_every_batches=0"], "train.log_every_batches=0 not allowed"),
    (["train.eval_bank=nope"], "train.eval_bank='nope': bank 'nope' not found"),
    (["train.eval_n=5000"], "train.eval_n=5000 not allowed; bank 'controller_3mm' has 2000 conditions"),
    (["train.hidden=[]"], "train.hidden=[] not allowed"),
    (["seed=-1"], "seed=-1 not allowed"),
]


@pytest.mark.parametrize("args,needle", TRAIN_CASES, ids=[" ".join(c[0]) for c in TRAIN_CASES])
def test_train_rejects_bad_values_before_building_the_env(args, needle, monkeypatch, capsys, tmp_path):
    import bookrl.factory

    built = []
    monkeypatch.setattr(bookrl.factory, "make_task", lambda *a, **k: built.append(1))
    code, lines = run_cli("bookrl.train", [*TRAIN, *args], monkeypatch, capsys, tmp_path)
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines
    assert not built


def test_bench_rejects_negative_steps(monkeypatch, capsys, tmp_path):
    code, lines = run_cli(
        "bookrl.bench", ["bench.steps=-5", "env.num_envs=1", "env.num_workers=0"], monkeypatch, capsys, tmp_path
    )
    assert code == 2 and lines == ["error: bench.steps=-5 not allowed; must be an integer >= 1"]


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["eval.bank=deploy_3p84mm"],  # the bank's own clearance, env default untouched
        ["env.clearance_mm=5", "eval.bank=clearance_5mm"],  # the override agrees with the bank
        ["env.clearance_mm=5", "env.perturbation_scale=0", "eval.bank=easy_5mm"],  # both agree with the bank
        ["env.clearance_mm=5", "env.book.randomize=true", "eval.bank=sampled"],
        ["env.book.randomize=true", "eval.bank=books_3mm"],
        ["+protocol=paired"],
        ["+protocol=robustness_perturbation", "protocol.point=0.5"],
        ["+rollout=default", "rollout.ids=[0,1]"],
        ["++export.out=somewhere"],
        ["logger=wandb"],
        ["robot=xarm7"],
        ["-m", "seed=0,1"],
    ],
)
def test_valid_configs_pass_the_checks(args):
    from bookrl.cli import precheck

    cfg = precheck(args)
    assert cfg is not None and cfg.seed == 0


def test_train_may_train_at_another_clearance_than_the_eval_bank():
    from bookrl.cli import precheck

    assert precheck(["+experiment=residual", "env.clearance_mm=5"], frozen_bank=False).env.clearance_mm == 5.0
    with pytest.raises(BookRLError, match="frozen bank"):
        precheck(["+experiment=nominal", "env.clearance_mm=5"])


def test_contact_and_drive_keys_are_typed_and_range_checked():
    """env.contact / env.control.drive are typed and range-checked; a contact spring needs both halves."""
    from bookrl.cli import precheck

    cfg = precheck(
        [
            "env.contact.erp=0.2",
            "env.contact.book_stiffness=3000",
            "env.contact.book_damping=100",
            "env.control.drive.wrench_limit=[1,1,1,1,1,1]",
            "env.control.drive.gravity_compensation=true",
            "++env.contact.engine.numSubSteps=2",
        ]
    )
    assert cfg.env.contact.erp == 0.2 and cfg.env.control.drive.gravity_compensation is True
    assert cfg.env.contact.engine.numSubSteps == 2
    with pytest.raises(BookRLError, match="env.contact.metrics='maybe' not allowed; must be true or false"):
        precheck(["env.contact.metrics=maybe"])
    with pytest.raises(BookRLError, match="env.control.drive.wrench_limit=.* must be a list of 6"):
        precheck(["env.control.drive.wrench_limit=[1,2]"])
    with pytest.raises(BookRLError, match="env.contact.book_stiffness=3000 with env.contact.book_damping=null not allowed"):
        precheck(["env.contact.book_stiffness=3000", "env.contact.book_damping=null"])
    with pytest.raises(BookRLError, match="env.contact.book_shape='ball' not allowed; allowed: box, hull"):
        precheck(["env.contact.book_shape=ball"])


# ------------------------------------------------------------------ checkpoints


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    from bookrl.training import train

    run = tmp_path_factory.mktemp("rel_run")
    return train(make_cfg(*TRAIN, "train.total_frames=128", "train.eval_n=0"), run)


@pytest.mark.slow
def test_resume_with_other_hidden_sizes_is_one_line_before_the_env(tiny_checkpoint, tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "bookrl.train",
        *TRAIN[:2],
        "env.num_workers=2",
        f"resume={tiny_checkpoint}",
        "train.hidden=[64,64]",
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    lines = error_lines(proc.stderr)
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr[-2000:]
    assert "train.hidden=[64, 64] does not match checkpoint" in lines[0] and "hidden [256, 256]" in lines[0]
    assert "run dir:" not in proc.stdout  # refused before the env (and its workers) were built


def test_a_directory_as_checkpoint_has_its_own_message(tiny_checkpoint):
    run_dir = Path(tiny_checkpoint).parent.parent
    with pytest.raises(BookRLError, match=r"is a directory; pass a checkpoint file, e\.g\. .*checkpoints/last\.pt"):
        ckpt.load(run_dir)


def test_a_checkpoint_without_meta_is_one_line(tiny_checkpoint, tmp_path):
    data = torch.load(tiny_checkpoint, weights_only=False)
    data.pop("meta")
    bad = tmp_path / "nometa.pt"
    ckpt.save(bad, data)  # sealed as it is now: the meta check, not the content hash, refuses it
    with pytest.raises(BookRLError, match="has no 'meta'") as err:
        ckpt.load(bad)
    assert "\n" not in str(err.value)
    with pytest.raises(BookRLError, match="has no complete 'meta'"):
        ckpt.check_compatible(data, bad, "residual")


# ------------------------------------------------------------------ env API


@pytest.fixture(scope="module")
def env2():
    from bookrl.factory import make_env

    env = make_env(make_cfg("+experiment=residual", "env.num_envs=2", "env.num_workers=0"))
    yield env
    env.close()


def test_step_before_reset_is_a_clear_error():
    from bookrl.factory import make_env

    env = make_env(make_cfg("+experiment=residual", "env.num_envs=2", "env.num_workers=0"))
    try:
        td = env.full_action_spec.zero()
        with pytest.raises(BookRLError, match=r"step\(\) before reset\(\)"):
            env.step(td)
        with pytest.raises(BookRLError, match=r"step\(\) before reset\(\)"):
            env.task.step(np.zeros((2, 6)))
    finally:
        env.close()


@pytest.mark.parametrize(
    "action",
    [
        torch.zeros(2, 5),
        torch.zeros(2, 7),
        torch.zeros(2, 1),
        torch.zeros(2, 6, dtype=torch.complex64),
        torch.zeros(2, 6, dtype=torch.bool),
    ],
    ids=["width5", "width7", "Nx1", "complex", "bool"],
)
def test_wrong_action_shape_or_dtype_names_the_expected_shape(env2, action):
    td = env2.reset()
    td.set("action", action)
    with pytest.raises(BookRLError, match=r"expected shape \(2, 6\)"):
        env2.step(td)


@pytest.mark.parametrize(
    "action",
    [np.zeros((2, 5)), np.zeros((2, 1)), np.zeros(6), np.zeros((2, 6), complex), np.array([["a"] * 6] * 2)],
    ids=["width5", "Nx1", "flat", "complex", "str"],
)
def test_task_step_rejects_a_wrong_action_shape_or_dtype(env2, action):
    env2.reset()
    with pytest.raises(BookRLError, match=r"expected shape \(2, 6\)"):
        env2.task.step(action)


# ------------------------------------------------------------------ bank cache and manifest


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setattr(banks, "CACHE_DIR", tmp_path)
    return tmp_path


def _easy():
    return make_cfg().env


def test_truncated_or_overwritten_cache_is_regenerated(cache):
    rows, _ = banks.load("easy_5mm", _easy(), 7)
    path = cache / "easy_5mm.npz"
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])  # truncated
    again, _ = banks.load("easy_5mm", _easy(), 7)
    assert banks.content_hash(again) == banks.content_hash(rows) and path.read_bytes() == good
    np.savez(path, index=np.arange(3))  # overwritten with other content
    again, _ = banks.load("easy_5mm", _easy(), 7)
    assert banks.content_hash(again) == banks.content_hash(rows)
    path.write_bytes(b"garbage")  # not a zip at all
    banks.load("easy_5mm", _easy(), 7)
    assert path.read_bytes() == good
    assert sorted(p.name for p in cache.iterdir()) == ["easy_5mm.npz"]  # no temporaries left


@pytest.mark.slow
def test_three_processes_first_use_of_a_bank_all_succeed(cache):
    code = (
        "import sys, time; from pathlib import Path; from bookrl import banks; from tests.conftest import make_cfg;"
        "banks.CACHE_DIR = Path(sys.argv[1]); env = make_cfg().env;"
        "t = float(sys.argv[2]);\nwhile time.time() < t: pass\n"
        "rows, _ = banks.load('perturbation_0p5', env, 7); print(banks.content_hash(rows))"
    )
    start = time.time() + 6.0  # after the imports of all three
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(cache), str(start)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], [o[1][-500:] for o in outs]
    assert {o[0].strip() for o in outs} == {banks.read_manifest()["perturbation_0p5"]["sha256"]}
    assert sorted(p.name for p in cache.iterdir()) == ["perturbation_0p5.npz"]


@pytest.fixture
def manifest(tmp_path, monkeypatch, cache):
    path = tmp_path / "manifest.json"
    path.write_text(banks.MANIFEST.read_text())
    monkeypatch.setattr(banks, "MANIFEST", path)
    return path


def test_invalid_manifest_is_one_line(manifest):
    manifest.write_text(manifest.read_text()[:-20])
    with pytest.raises(BookRLError, match=r"banks/manifest.json is not valid JSON \(line \d+, column \d+") as err:
        banks.load("easy_5mm", _easy(), 7)
    assert "\n" not in str(err.value)


def test_manifest_n_disagreeing_with_the_bank_is_refused(manifest):
    data = json.loads(manifest.read_text())
    data["easy_5mm"]["n"] = 8
    manifest.write_text(json.dumps(data))
    with pytest.raises(BookRLError, match="says bank 'easy_5mm' has n=8, but its recipe .* has n=16"):
        banks.load("easy_5mm", _easy(), 7)


def test_hash_mismatch_names_both_full_hashes(manifest):
    data = json.loads(manifest.read_text())
    right = data["easy_5mm"]["sha256"]
    data["easy_5mm"]["sha256"] = "0" * 64
    manifest.write_text(json.dumps(data))
    with pytest.raises(BookRLError) as err:
        banks.load("easy_5mm", _easy(), 7)
    assert right in str(err.value) and "0" * 64 in str(err.value)


# ------------------------------------------------------------------ workers never outlive or block their parent


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has exited (only its parent has not collected it)


def _wait_for_workers(proc, count, timeout=90.0) -> list[int]:
    deadline = time.time() + timeout
    while time.time() < deadline:
        kids = _children(proc.pid)
        if len(kids) >= count:
            return kids
        assert proc.poll() is None, "command ended before its workers started"
        time.sleep(0.2)
    raise AssertionError("workers did not start")


@pytest.mark.slow
@linux_only
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_workers_exit_when_the_evaluation_is_killed(sig, tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "bookrl.evaluate",
        "+experiment=nominal",
        "eval.n=64",
        "env.num_envs=4",
        "env.num_workers=2",
        "eval.progress=false",
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = _wait_for_workers(proc, 2)
    time.sleep(1.0)  # stepping
    proc.send_signal(sig)
    proc.wait(timeout=30)
    time.sleep(5.0)
    alive = [w for w in workers if _alive(w)]
    for w in alive:  # do not leave them behind when the test fails
        os.kill(w, signal.SIGKILL)
    assert not alive


@linux_only
@pytest.mark.slow
def test_an_error_inside_training_with_workers_exits_within_30s_with_one_line(tmp_path):
    """A worker dies in the middle of training: the parent reports it in one line, writes its
    checkpoint, closes the other worker and exits with code 2 (it used to wait forever)."""
    cmd = [
        sys.executable,
        "-m",
        "bookrl.train",
        *TRAIN[:2],
        "env.num_workers=2",
        "train.total_frames=1000000",
        "train.checkpoint_every_frames=100000000",
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    workers = _wait_for_workers(proc, 2)
    log = tmp_path / "logs" / "scalars" / "rollout" / "success_trailing.csv"
    deadline = time.time() + 120
    while not log.exists() and time.time() < deadline:  # training is under way
        time.sleep(0.2)
    os.kill(workers[0], signal.SIGKILL)
    t0 = time.time()
    try:
        out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        raise
    assert time.time() - t0 < 30 and proc.returncode == 2
    errors = [line for line in err.splitlines() if "error" in line.lower() or "Traceback" in line]
    assert len(errors) == 1 and errors[0].startswith("error: scene worker 0"), err[-2000:]
    assert not any(_alive(w) for w in workers)
    assert ckpt.load(tmp_path / "checkpoints" / "last.pt")["frames"] > 0


def test_an_error_after_the_env_is_built_closes_the_workers(tmp_path):
    """train() itself (no command-line checks): a failure between building the env and the loop."""
    from bookrl.training import train

    cfg = make_cfg(*TRAIN[:2], "env.num_workers=2", "logger.backend=foo")
    with pytest.raises(BookRLError, match="logger 'foo' unknown"):
        train(cfg, tmp_path)
    assert multiprocessing.active_children() == []


@pytest.mark.slow
def test_a_script_that_never_closes_its_env_exits_promptly():
    code = (
        "from tests.conftest import make_cfg; from bookrl.factory import make_env;"
        "env = make_env(make_cfg('+experiment=nominal', 'env.num_envs=2', 'env.num_workers=2')); env.reset();"
        "raise SystemExit(3)"
    )
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=90)
    assert proc.returncode == 3 and time.time() - t0 < 90
