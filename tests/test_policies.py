"""The shipped policies (policies/): listed with their hashes, verified on load, and they evaluate as
recorded."""

import csv
import json
import shutil
from pathlib import Path

import pytest

from bookrl import checkpoint as ckpt
from bookrl.errors import BookRLError
from bookrl.evaluation import evaluate
from bookrl.manifest import sha256
from bookrl.numerics import vector_isa
from tests.conftest import make_cfg
from tools.record_policies import RECORDED_ROWS, overrides, recorded_path

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "policies"
MANIFEST = json.loads((POLICIES / "manifest.json").read_text())["policies"]
REQUIRED = (
    "file",
    "sha256",
    "bytes",
    "export",
    "controller",
    "robot",
    "seed",
    "frames",
    "wall_s",
    "commit",
    "training_summary",
    "physics",
)


def _files(entry):
    return [entry, *entry["export"]]


@pytest.mark.parametrize("entry", MANIFEST, ids=[e["file"] for e in MANIFEST])
def test_every_shipped_file_is_listed_with_its_hash_and_under_2_mb(entry):
    assert all(k in entry for k in REQUIRED), [k for k in REQUIRED if k not in entry]
    for f in _files(entry):
        path = POLICIES / f["file"]
        assert path.stat().st_size == f["bytes"] < 2 * 1024 * 1024
        assert sha256(path) == f["sha256"], f["file"]


@pytest.mark.parametrize("entry", MANIFEST, ids=[e["file"] for e in MANIFEST])
def test_a_shipped_checkpoint_loads_as_what_its_manifest_says(entry):
    data = ckpt.load(POLICIES / entry["file"])
    assert data["meta"]["mode"] == entry["controller"]
    assert data["meta"]["robot"] == entry["robot"]
    assert data["frames"] == entry["frames"]
    assert data["config"]["seed"] == entry["seed"]


def test_a_changed_shipped_checkpoint_is_refused_in_one_line(tmp_path):
    entry = MANIFEST[0]
    shutil.copy(POLICIES / "manifest.json", tmp_path / "manifest.json")
    bad = tmp_path / entry["file"]
    raw = bytearray((POLICIES / entry["file"]).read_bytes())
    raw[-100] ^= 0xFF  # one flipped byte
    bad.write_bytes(bytes(raw))
    with pytest.raises(BookRLError, match="sha256") as err:
        ckpt.load(bad)
    assert "\n" not in str(err.value) and entry["file"] in str(err.value)


@pytest.mark.slow
@pytest.mark.parametrize("entry", [e for e in MANIFEST if "evaluation" in e], ids=lambda e: e["file"])
def test_a_shipped_policy_evaluates_as_recorded(entry, tmp_path):
    """The first 16 conditions of the recorded evaluation (run with the default 16 scenes) give the same
    outcomes now. (With another number of scenes the policy's batched matrix products round differently,
    and contact-rich episodes can end a few steps apart; on a CPU of another vector ISA, too: the
    recording of this machine's ISA is the reference, tools/record_policies.py.)"""
    path = recorded_path(entry, vector_isa())
    if not path.is_file():
        pytest.skip(f"no recorded evaluation of {entry['file']} on this CPU's vector ISA: tools/record_policies.py")
    with open(path) as f:
        want = list(csv.DictReader(f))[:RECORDED_ROWS]
    cfg = make_cfg(*overrides(entry))
    evaluate(cfg, tmp_path)
    with open(tmp_path / "results.csv") as f:
        got = list(csv.DictReader(f))
    for key in ("id", "success", "failure_mode", "steps"):
        assert [r[key] for r in got] == [r[key] for r in want], key


def test_a_changed_shipped_export_is_refused_by_the_runtime(tmp_path):
    from bookrl.runtime import ResidualRuntime

    entry = MANIFEST[0]
    name = entry["file"].removesuffix(".pt")
    shutil.copy(POLICIES / "manifest.json", tmp_path / "manifest.json")
    shutil.copytree(POLICIES / name, tmp_path / name)
    rt = ResidualRuntime.load(tmp_path / name / "policy.pt", tmp_path / name / "policy_meta.json")
    assert rt.mode == entry["controller"]
    meta = tmp_path / name / "policy_meta.json"
    meta.write_text(meta.read_text().replace('"seat_depth_m": ', '"seat_depth_m": 1'))
    with pytest.raises(BookRLError, match="sha256"):
        ResidualRuntime.load(tmp_path / name / "policy.pt", meta)


def test_the_reproduce_command_refuses_a_policy_not_shipped_in_one_line(tmp_path):
    import os
    import subprocess

    env = {**os.environ, "RESIDUAL": "residual_quick_s0,no_such_policy", "PPO_ONLY": ""}
    out = subprocess.run(
        ["bash", str(ROOT / "tools" / "reproduce.sh"), str(tmp_path / "out")], env=env, capture_output=True, text=True
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [out.stderr.strip()] and "policies/no_such_policy.pt not found" in out.stderr
    assert not (tmp_path / "out").exists()  # nothing ran


def test_the_recorded_reference_is_the_manifest_evaluation_on_its_own_isa_and_a_16_row_file_elsewhere():
    entry = {"file": "p.pt", "evaluation": {"bank": "controller_3mm", "n": 500, "cpu_isa": "avx512"}}
    assert recorded_path(entry, "avx512").relative_to(ROOT).as_posix() == "docs/results/policies/p/controller_3mm_500.csv"
    assert recorded_path(entry, "avx2").relative_to(ROOT).as_posix() == "docs/results/policies/p/avx2/controller_3mm_16.csv"


@pytest.mark.slow
def test_recording_an_unknown_policy_is_one_line_error():
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "record_policies.py"), "no_such_policy"], capture_output=True, text=True, cwd=ROOT
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("error: policy 'no_such_policy' has no evaluation")


@pytest.mark.slow
def test_rerecording_refuses_an_unknown_policy_and_an_evaluation_of_another_bank_in_one_line(tmp_path):
    import subprocess
    import sys

    entry = next(e for e in MANIFEST if "evaluation" in e)
    other = {"checkpoint": f"policies/{entry['file']}", "bank": "deploy_3p84mm", "n": 512}
    (tmp_path / "summary.json").write_text(json.dumps(other))
    tool = str(ROOT / "tools" / "rerecord_policy.py")
    for args, start in (
        (["no_such_policy", str(tmp_path)], "error: policy 'no_such_policy' is not in policies/manifest.json"),
        ([entry["file"].removesuffix(".pt"), str(tmp_path)], f"error: {tmp_path}: an evaluation of policies/{entry['file']}"),
    ):
        out = subprocess.run([sys.executable, tool, *args], capture_output=True, text=True, cwd=ROOT)
        assert out.returncode == 2, out.stderr
        assert out.stderr.strip().splitlines()[-1].startswith(start), out.stderr
