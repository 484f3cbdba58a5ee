"""Bad input: one line naming the value and what is allowed, non-zero exit, no traceback, from the
real command in its own process (the unknown-bank case and many more run in-process in
test_reliability.py)."""

import subprocess
import sys

import pytest

CASES = [
    (["robot=ur5"], "unknown robot 'ur5'"),
    (["env.clearance_mm=-1"], "env.clearance_mm=-1 not allowed"),
    (["env.num_envs=0"], "env.num_envs=0"),
    (["+experiment=residual", "checkpoint=outputs/does_not_exist.pt"], "does_not_exist.pt"),
]


@pytest.mark.parametrize("args,needle", CASES, ids=[c[1] for c in CASES])
def test_bad_input_is_one_line_naming_the_value_and_a_nonzero_exit(args, needle):
    experiment = [] if any(a.startswith("+experiment=") for a in args) else ["+experiment=nominal"]
    cmd = [
        sys.executable,
        "-m",
        "bookrl.evaluate",
        *experiment,
        "eval.n=1",
        "env.num_workers=0",
        "eval.progress=false",
        "hydra.run.dir=outputs/test_cli",
        *args,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln and not ln.startswith("pybullet build time")]
    assert proc.returncode != 0
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0] and "Traceback" not in proc.stderr


def test_the_banks_command_lists_every_bank_of_the_manifest():
    """python -m bookrl.banks (bookrl/banks.py hands over to bookrl.banks_command): one line per bank, exit 0."""
    import json
    from pathlib import Path

    manifest = json.loads((Path(__file__).resolve().parents[1] / "banks" / "manifest.json").read_text())
    proc = subprocess.run([sys.executable, "-m", "bookrl.banks"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert [line.split()[0] for line in proc.stdout.splitlines()] == list(manifest)
