"""Record what the shipped policies give on this machine's vector ISA: the reference of tests/test_policies.py.

    python tools/record_policies.py [NAME ...]     (default: every policy in policies/manifest.json with an evaluation)

Per-episode results reproduce only on CPUs of the vector ISA they were computed on (bookrl.numerics). A
policy's manifest evaluation (docs/results/policies/NAME/BANK_N.csv, its `cpu_isa`) is the reference on
that ISA; for another one this writes docs/results/policies/NAME/ISA/BANK_16.csv: the first RECORDED_ROWS
conditions of the same bank, run as the test runs them (RECORDED_ROWS scenes, in-process).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "policies"
RECORDED = ROOT / "docs" / "results" / "policies"
RECORDED_ROWS = 16  # conditions (and scenes) of the test's evaluation


def recorded_path(entry: dict, isa: str) -> Path:
    """The results file a shipped policy's test compares with on vector ISA `isa`."""
    name, ev = entry["file"].removesuffix(".pt"), entry["evaluation"]
    if ev.get("cpu_isa") == isa:
        return RECORDED / name / f"{ev['bank']}_{ev['n']}.csv"
    return RECORDED / name / isa / f"{ev['bank']}_{RECORDED_ROWS}.csv"


def overrides(entry: dict) -> list[str]:
    """The evaluation the test runs: the manifest evaluation's bank, its first RECORDED_ROWS conditions, on the physics
    and under the verdict it was recorded with (a policy of the soft model: env=soft and the paper's verdict)."""
    soft = ["env=soft", "env.success.max_overlap_mm=null"] if entry["physics"] == "soft" else []
    return [
        *soft,
        f"+experiment={entry.get('experiment', entry['controller'])}",
        f"checkpoint={POLICIES / entry['file']}",
        f"eval.bank={entry['evaluation']['bank']}",
        f"eval.n={RECORDED_ROWS}",
        f"env.num_envs={RECORDED_ROWS}",
        "env.num_workers=0",
        "eval.progress=false",
    ]


def main(argv=None) -> int:
    from bookrl.config import compose_config
    from bookrl.errors import require
    from bookrl.evaluation import evaluate
    from bookrl.numerics import vector_isa

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="policies (file stems in policies/manifest.json); default: all")
    a = ap.parse_args(argv)
    entries = [e for e in json.loads((POLICIES / "manifest.json").read_text())["policies"] if "evaluation" in e]
    known = {e["file"].removesuffix(".pt"): e for e in entries}
    for name in a.names:
        require(name in known, f"policy '{name}' has no evaluation in policies/manifest.json; known: {', '.join(known)}")
    isa = vector_isa()
    for name in a.names or list(known):
        entry, out = known[name], recorded_path(known[name], isa)
        if entry["evaluation"].get("cpu_isa") == isa:
            print(f"{name}: its manifest evaluation was made on {isa}: {out.relative_to(ROOT)}", file=sys.stderr)
            continue
        cfg = compose_config(overrides(entry))
        with tempfile.TemporaryDirectory() as d:
            s = evaluate(cfg, Path(d))
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(Path(d) / "results.csv", out)
        print(f"{name}: {s['success_rate']:.3f} on {RECORDED_ROWS} -> {out.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    from bookrl.cli import cli_guard

    sys.exit(cli_guard(main)())  # a BookRLError (an unknown policy): one line on stderr, exit code 2
