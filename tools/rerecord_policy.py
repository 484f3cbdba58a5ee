"""Re-record a shipped policy where it runs now: after a change of the default controller rules or physics, its
export, its manifest evaluation and its recorded per-condition results follow the new default.

    python tools/rerecord_policy.py NAME EVAL_DIR

NAME is a file stem in policies/manifest.json; EVAL_DIR a `bookrl.evaluate` run of policies/NAME.pt on the bank and
number of conditions of its manifest evaluation, under the default it is re-recorded for. Rewrites policies/NAME/
(policy.pt, policy_meta.json: the export takes the controller rules of where it runs), the entry's export hashes and
"evaluation" (EVAL_DIR's summary.json), and docs/results/policies/NAME/BANK_N.csv (EVAL_DIR's results.csv); the
recordings of other vector ISAs go (tools/record_policies.py writes them anew there). The checkpoint, its hash and
its training record stay as they are.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tools.record_policies import RECORDED  # noqa: E402
from tools.ship_policy import EVAL_KEYS, POLICIES, _file_entry  # noqa: E402


def main(argv=None) -> int:
    from bookrl import manifest
    from bookrl.errors import require

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("name")
    ap.add_argument("eval_dir", type=Path)
    a = ap.parse_args(argv)
    path = POLICIES / manifest.MANIFEST
    listing = json.loads(path.read_text())
    entries = {e["file"].removesuffix(".pt"): e for e in listing["policies"]}
    require(a.name in entries, f"policy '{a.name}' is not in policies/manifest.json; known: {', '.join(entries)}")
    entry = entries[a.name]
    summary_path = a.eval_dir / "summary.json"
    require(summary_path.is_file(), f"{a.eval_dir}: no summary.json (a bookrl.evaluate run directory is needed)")
    ev = json.loads(summary_path.read_text())
    old = entry.get("evaluation") or {}
    require(
        ev.get("checkpoint") == f"policies/{entry['file']}" and (ev["bank"], ev["n"]) == (old.get("bank"), old.get("n")),
        f"{a.eval_dir}: an evaluation of {ev.get('checkpoint')} on {ev.get('bank')} x {ev.get('n')}; needed: "
        f"policies/{entry['file']} on {old.get('bank')} x {old.get('n')}",
    )
    out = POLICIES / a.name
    cmd = [sys.executable, "-m", "bookrl.export", f"+experiment={entry.get('experiment', entry['controller'])}"]
    args = [f"checkpoint=policies/{entry['file']}", f"export.out=policies/{a.name}", "export.force=true"]  # its own export
    subprocess.run([*cmd, *args], cwd=ROOT, check=True)
    entry["export"] = [_file_entry(out / f) for f in ("policy.pt", "policy_meta.json")]
    entry["evaluation"] = {k: ev[k] for k in EVAL_KEYS if k in ev}
    recorded = RECORDED / a.name
    for isa_dir in (d for d in recorded.glob("*") if d.is_dir()):
        shutil.rmtree(isa_dir)
    recorded.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(a.eval_dir / "results.csv", recorded / f"{ev['bank']}_{ev['n']}.csv")
    path.write_text(json.dumps(listing, indent=1) + "\n")
    print(json.dumps({"rerecorded": entry["file"], "success_rate": ev["success_rate"]}))
    return 0


if __name__ == "__main__":
    from bookrl.cli import cli_guard

    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
