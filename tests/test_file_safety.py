"""Nothing overwrites what it does not own: a run dir is locked by the training writing it; park, unpark, ship and
export refuse a destination that holds something else (or a shipped name) unless forced, refuse names that leave
policies/, and leave nothing half-done on an error. Every refusal is one line naming the path or name, and changes
nothing (file listings and bytes compared before and after). Nothing here writes into policies/ or runs/: the tools'
POLICIES / ROOT point at copies under tmp_path."""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from bookrl import checkpoint as ckpt
from bookrl import manifest
from bookrl.cli import cli_guard
from bookrl.errors import BookRLError
from bookrl.training import train
from tests.conftest import make_cfg
from tools import park_run, ship_policy

TINY = ["+experiment=residual", "train=tiny", "env.num_workers=0", "logger=csv"]
HYDRA_OWN = (".hydra", "train.log", "export.log")  # what Hydra writes into a run dir before the command runs


def snapshot(root: Path, skip=()) -> dict:
    """Every path under root -> sha256 of its bytes (None for a directory); paths under a `skip` name left out."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root)
        if rel.parts[0] in skip:
            continue
        out[rel.as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None
    return out


def one_line_error(capsys_or_text) -> str:
    err = capsys_or_text if isinstance(capsys_or_text, str) else capsys_or_text.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def exits_2(fn, argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        cli_guard(fn)(argv)
    assert exit_.value.code == 2
    return one_line_error(capsys)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished tiny run dir (checkpoints, logs, train_summary.json), never written by the tests (they copy it)."""
    run = tmp_path_factory.mktemp("trained") / "run"
    train(make_cfg(*TINY), run)
    return run


def copy_run(trained: Path, dest: Path) -> Path:
    shutil.copytree(trained, dest)
    return dest


HOLDER = """import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
fcntl.flock(fd, fcntl.LOCK_EX)
os.ftruncate(fd, 0)
os.write(fd, str(os.getpid()).encode())
print("locked", flush=True)
time.sleep(600)
"""


@contextlib.contextmanager
def another_writer(run_dir: Path):
    """Another process holding run_dir's lock (as a training writing it does)."""
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(run_dir / ".lock")], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        yield proc
    finally:
        proc.kill()
        proc.wait()


# --- 1. the run-dir lock --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_second_training_into_a_run_dir_being_written_stops_at_once_touching_nothing(trained, tmp_path):
    run = copy_run(trained, tmp_path / "run")
    with another_writer(run) as holder:
        before = snapshot(run)
        with pytest.raises(BookRLError, match="another process") as err:
            train(make_cfg(*TINY, "train.total_frames=2048"), run)
        assert str(run) in str(err.value) and f"pid {holder.pid}" in str(err.value) and "\n" not in str(err.value)
        assert snapshot(run) == before
        # the command: exit 2, one line, before Hydra writes its own files into the run dir
        cmd = [sys.executable, "-m", "bookrl.train", *TINY, "train.total_frames=2048", f"hydra.run.dir={run}"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        assert res.returncode == 2, res.stderr
        line = one_line_error(res.stderr)
        assert str(run) in line and "another process" in line
        assert snapshot(run) == before


@pytest.mark.slow
def test_the_dir_of_a_killed_run_is_not_left_locked_and_its_run_resumes(trained, tmp_path):
    run = copy_run(trained, tmp_path / "run")
    with another_writer(run) as holder:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    out = train(make_cfg(*TINY, "train.total_frames=1152"), run)  # resumes from its own last.pt: one more batch
    assert ckpt.load(out)["frames"] == 1152


# --- 2. park / unpark -----------------------------------------------------------------------------------------------


def test_park_refuses_another_runs_run_dir_and_keeps_its_logs(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path / "run")
    other = copy_run(trained, tmp_path / "other")  # another training's run dir: logs/, checkpoints/
    before = snapshot(other)
    line = exits_2(park_run.main, ["park", str(run), str(other)], capsys)
    assert str(other) in line and "not a parked run" in line
    assert snapshot(other) == before


def test_park_refuses_the_parked_folder_of_another_run(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path / "run")
    dest = tmp_path / "runs" / "tiny"
    park_run.park(run, dest)
    # another run, from scratch, seed 7, further along: not a continuation of the one parked in dest
    other = copy_run(trained, tmp_path / "other")
    data = torch.load(other / "checkpoints" / "last.pt", weights_only=False)
    data["frames"], data["config"]["seed"] = 2048, 7
    ckpt.save(other / "checkpoints" / "last.pt", {k: v for k, v in data.items() if k != "format"})
    summary = json.loads((other / "train_summary.json").read_text())
    (other / "train_summary.json").write_text(json.dumps({**summary, "frames": 2048, "frames_start": 0}))
    before = snapshot(tmp_path / "runs")
    line = exits_2(park_run.main, ["park", str(other), str(dest)], capsys)
    assert str(dest) in line and "another run" in line
    assert snapshot(tmp_path / "runs") == before


@pytest.mark.slow
def test_park_leaves_the_parked_folder_as_it_was_when_it_fails_half_way(trained, tmp_path, monkeypatch):
    run = copy_run(trained, tmp_path / "run")
    dest = tmp_path / "runs" / "tiny"
    park_run.park(run, dest)
    run2 = tmp_path / "run2"
    park_run.unpark(dest, run2)
    train(make_cfg(*TINY, "train.total_frames=1152"), run2)
    before = snapshot(tmp_path / "runs")

    def broken(src, dst, max_step):
        (dst / "half.csv").parent.mkdir(parents=True, exist_ok=True)
        (dst / "half.csv").write_text("1,")
        raise OSError("disk full")

    monkeypatch.setattr(park_run, "_copy_scalars", broken)
    with pytest.raises(OSError, match="disk full"):
        park_run.park(run2, dest)
    assert snapshot(tmp_path / "runs") == before  # no half-built folder beside it either
    monkeypatch.undo()
    park_run.park(run2, dest)  # the same run continued: parked again
    assert [c["frames"] for c in json.loads((dest / "chunks.json").read_text())["chunks"]] == [1024, 1152]


def test_park_refuses_a_run_dir_a_training_is_writing(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path / "run")
    with another_writer(run):
        line = exits_2(park_run.main, ["park", str(run), str(tmp_path / "runs" / "x")], capsys)
    assert str(run) in line and "another process" in line and not (tmp_path / "runs").exists()


def test_unpark_refuses_a_non_empty_run_dir_unless_forced(trained, tmp_path, capsys):
    parked = tmp_path / "runs" / "tiny"
    park_run.park(copy_run(trained, tmp_path / "run"), parked)
    target = copy_run(trained, tmp_path / "target")
    (target / "checkpoints" / "last.pt").unlink()  # not even a last.pt: its other files are still another run's
    before = snapshot(target)
    line = exits_2(park_run.main, ["unpark", str(parked), str(target)], capsys)
    assert str(target) in line and "not empty" in line and "--force" in line
    assert snapshot(target) == before
    assert park_run.main(["unpark", str(parked), str(target), "--force"]) == 0
    assert (target / "checkpoints" / "last.pt").read_bytes() == (parked / "last.pt").read_bytes()
    assert snapshot(target / "logs") == snapshot(parked / "logs")
    assert not [p for p in target.iterdir() if p.name.startswith(".unpark")]


# --- 3. ship --------------------------------------------------------------------------------------------------------


@pytest.fixture
def repo(trained, tmp_path, monkeypatch):
    """A repository copy whose policies/ ships one policy, 'shipped'; the tool points at it."""
    root = tmp_path / "repo"
    pol = root / "policies"
    (pol / "shipped").mkdir(parents=True)
    shutil.copyfile(trained / "checkpoints" / "last.pt", pol / "shipped.pt")
    (pol / "shipped" / "policy.pt").write_bytes(b"scripted")
    (pol / "shipped" / "policy_meta.json").write_text("{}")
    monkeypatch.setattr(ship_policy, "ROOT", root)
    monkeypatch.setattr(ship_policy, "POLICIES", pol)
    entry = {
        **ship_policy._file_entry(pol / "shipped.pt"),
        "export": [ship_policy._file_entry(pol / "shipped" / f) for f in ("policy.pt", "policy_meta.json")],
    }
    (pol / manifest.MANIFEST).write_text(json.dumps({"format": 1, "policies": [entry]}, indent=1) + "\n")
    return root


@pytest.mark.parametrize("name", ["../x", "", "a/b", ".hidden", "..", "x/../../y", "/abs", "sp ace"])
def test_ship_refuses_a_name_that_is_not_a_plain_file_stem(repo, trained, tmp_path, capsys, name):
    before = snapshot(tmp_path)
    line = exits_2(ship_policy.main, [str(trained), name], capsys)
    assert repr(name) in line and "plain file stem" in line
    assert snapshot(tmp_path) == before


def test_ship_refuses_a_shipped_name_and_one_present_in_policies_unless_forced(repo, trained, tmp_path, capsys):
    before = snapshot(tmp_path)
    line = exits_2(ship_policy.main, [str(trained), "shipped"], capsys)
    assert "'shipped'" in line and "already shipped" in line and "--force" in line
    (repo / "policies" / "stray").mkdir()  # in policies/, though no manifest lists it
    before = snapshot(tmp_path)
    line = exits_2(ship_policy.main, [str(trained), "stray"], capsys)
    assert "'stray'" in line and str(repo / "policies" / "stray") in line
    assert snapshot(tmp_path) == before
    line = exits_2(ship_policy.main, [str(trained), "manifest.json", "--force"], capsys)  # never, even forced
    assert "'manifest.json'" in line and snapshot(tmp_path) == before


def fake_export(fail: bool):
    def run(stage, name, experiment):
        out = stage / "policies" / name
        out.mkdir(parents=True)
        (out / "policy.pt").write_bytes(b"half" if fail else b"new scripted")
        if fail:
            raise BookRLError(f"exporting '{name}' failed (bookrl.export exit 1)")
        (out / "policy_meta.json").write_text('{"new": 1}')

    return run


def test_a_forced_ship_that_fails_half_way_changes_nothing_in_policies(repo, trained, tmp_path, capsys, monkeypatch):
    before = snapshot(tmp_path)
    monkeypatch.setattr(ship_policy, "_export", fake_export(fail=True))
    line = exits_2(ship_policy.main, [str(trained), "shipped", "--force"], capsys)
    assert "'shipped'" in line
    assert snapshot(tmp_path) == before
    # failing at the very last step, the manifest: every file moved into place is moved back
    monkeypatch.setattr(ship_policy, "_export", fake_export(fail=False))
    real = ship_policy.os.replace

    def replace(src, dst):
        if Path(dst).name == manifest.MANIFEST:
            raise OSError("disk full")
        return real(src, dst)

    monkeypatch.setattr(ship_policy.os, "replace", replace)
    with pytest.raises(OSError, match="disk full"):
        ship_policy.main([str(trained), "shipped", "--force"])
    assert snapshot(tmp_path) == before
    monkeypatch.setattr(ship_policy.os, "replace", real)
    assert ship_policy.main([str(trained), "shipped", "--force"]) == 0  # forced, complete: replaced
    assert (repo / "policies" / "shipped" / "policy.pt").read_bytes() == b"new scripted"
    entries = json.loads((repo / "policies" / manifest.MANIFEST).read_text())["policies"]
    assert [e["file"] for e in entries] == ["shipped.pt"] and entries[0]["export"][0]["sha256"] == manifest.sha256(
        repo / "policies" / "shipped" / "policy.pt"
    )
    assert sorted(p.name for p in (repo / "policies").iterdir()) == ["manifest.json", "shipped", "shipped.pt"]


@pytest.mark.slow
def test_ship_builds_the_policy_and_its_export_and_records_it(repo, trained):
    assert ship_policy.main([str(trained), "tiny_s0", "--note", "test"]) == 0
    pol = repo / "policies"
    assert sorted(p.name for p in pol.iterdir()) == ["manifest.json", "shipped", "shipped.pt", "tiny_s0", "tiny_s0.pt"]
    entry = json.loads((pol / manifest.MANIFEST).read_text())["policies"][-1]
    assert entry["file"] == "tiny_s0.pt" and [f["file"] for f in entry["export"]] == [
        "tiny_s0/policy.pt",
        "tiny_s0/policy_meta.json",
    ]
    assert json.loads((pol / "tiny_s0" / "policy_meta.json").read_text())["checkpoint"] == "policies/tiny_s0.pt"
    assert ckpt.load(pol / "tiny_s0.pt")["frames"] == 1024  # its listed sha256 checked
    manifest.verify_shipped(pol / "tiny_s0" / "policy.pt")


# --- 4. export ------------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_export_refuses_a_shipped_export_in_one_line(repo, trained, tmp_path):
    before = snapshot(tmp_path, skip=("hydra",))
    out = repo / "policies" / "shipped"
    cmd = [sys.executable, "-m", "bookrl.export", *TINY[:1], f"checkpoint={trained / 'checkpoints' / 'last.pt'}"]
    res = subprocess.run([*cmd, f"export.out={out}", f"hydra.run.dir={tmp_path / 'hydra'}"], capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    line = one_line_error(res.stderr)
    assert str(out) in line and "shipped" in line and "export.force=true" in line
    assert snapshot(tmp_path, skip=("hydra",)) == before


def test_export_refuses_a_non_empty_dir_unless_forced_and_writes_nothing_half(trained, tmp_path):
    from bookrl.exporting.export import export

    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    checkpoint = f"checkpoint={trained / 'checkpoints' / 'last.pt'}"
    with pytest.raises(BookRLError, match="not empty") as err:
        export(make_cfg(*TINY[:1], checkpoint), out)
    assert str(out) in str(err.value) and "\n" not in str(err.value)
    assert snapshot(out) == {"notes.txt": hashlib.sha256(b"mine").hexdigest()}
    export(make_cfg(*TINY[:1], checkpoint, "++export.force=true"), out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "policy.pt", "policy_meta.json"]  # no temporary file


def test_an_export_that_fails_writing_leaves_no_file_and_no_new_dir(tmp_path):
    from bookrl.exporting.out_dir import write_atomically

    def broken(path):
        raise OSError("disk full")

    for out in (tmp_path / "new", tmp_path / "old"):
        (tmp_path / "old").mkdir(exist_ok=True)
        with pytest.raises(OSError):
            write_atomically(out, {"policy.pt": lambda p: p.write_bytes(b"x"), "policy_meta.json": broken})
    assert snapshot(tmp_path) == {"old": None}


@pytest.mark.slow
def test_export_into_its_own_run_dir_and_not_into_an_export_already_there(tmp_path):
    cmd = [sys.executable, "-m", "bookrl.export", "+experiment=nominal", f"hydra.run.dir={tmp_path}"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "policy_meta.json").is_file() and res.stdout.strip().splitlines()[-1] == str(tmp_path)
    before = snapshot(tmp_path, skip=HYDRA_OWN)
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 2 and str(tmp_path) in one_line_error(res.stderr)
    assert snapshot(tmp_path, skip=HYDRA_OWN) == before
