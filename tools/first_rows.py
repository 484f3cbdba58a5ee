"""The first N rows of a protocol's bank, as `bookrl.evaluate` would summarise an N-row run of them, taken from
the protocol's results instead of running them again (bookrl.evaluation.first_rows_summary).

    python tools/first_rows.py PROTOCOL_DIR N OUT_DIR [--prefix NAME] [--controllers nominal,residual]

For each run of PROTOCOL_DIR/protocol_summary.json whose controller is listed, writes OUT_DIR/NAME_TAG/
(summary.json, results.csv), TAG being `nominal` or CONTROLLER_<checkpoint file stem> (tools/run_protocols.sh
names its per-policy runs so). tools/run_protocols.sh takes the fixed-neighbour Panda reference of its extras
(first 200 rows of controller_3mm) from controller_comparison this way.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bookrl.cli import cli_guard
from bookrl.errors import require
from bookrl.evaluation import first_rows_summary, write_results


def tag(entry: dict) -> str:
    ck = entry.get("checkpoint")
    return entry["controller"] if ck is None else f"{entry['controller']}_{Path(ck).stem}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("protocol_dir", type=Path)
    ap.add_argument("n", type=int)
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--prefix", default="static200")
    ap.add_argument("--controllers", default="nominal,residual")
    a = ap.parse_args(argv)
    path = a.protocol_dir / "protocol_summary.json"
    require(path.is_file(), f"{path} not found (a bookrl.protocol run dir has one)")
    require(a.n > 0, f"N must be a positive number of rows, got {a.n}")
    wanted = set(a.controllers.split(","))
    for entry in json.loads(path.read_text()):
        if entry["controller"] not in wanted:
            continue
        summary, results = first_rows_summary(entry, a.n)
        out = a.out_dir / f"{a.prefix}_{tag(entry)}"
        out.mkdir(parents=True, exist_ok=True)
        write_results(out / "results.csv", results)
        summary["results_path"] = str(out / "results.csv")
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
        print(f"{out}: success {summary['success_rate']:.3f} of the first {a.n} ({summary['derived_from']})")
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError: one line on stderr, exit code 2
