"""Collect evaluation summaries into one markdown report next to the paper's numbers.

Usage::

    python -m bookrl.report DIR [DIR ...] [--out PATH]

Each DIR is searched recursively for

- ``summary.json``: one protocol result (keys: protocol, controller, robot, bank,
  n, clearance_mm, perturbation_scale, success_rate in [0, 1], ci_low, ci_high;
  optional seed, checkpoint, failures {mode: count}, wall_s);
- ``protocol_summary.json``: a list of such dicts;
- ``paired.json``: the paired protocol ({"protocol": "paired", "table": {...},
  "marginal": {level: {controller: rate}}}, optional "controller_a" /
  "controller_b" naming the table's A and B).

Rows are grouped by protocol, controller, training budget (``train_frames``, shown
beside the controller: residual (10M)), clearance, perturbation scale, bank, robot,
neighbours and control rate; several seeds in a group are shown as mean +- sample SD,
a single result as its rate with the Wilson 95 % interval. Beside them: failure modes, and the physical
quantities behind each rate (overlap, shelf force, in-hand slip: median / p90 of the per-episode maxima).
The report (default ``DIR/report.md`` of the first DIR) also links every ``*.png`` found under the DIRs.
The work is bookrl.reporting's (summaries, groups, sections, document).
"""

from __future__ import annotations

import argparse
import sys

from bookrl.reporting.document import run
from bookrl.reporting.summaries import ReportError


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m bookrl.report", description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", metavar="DIR", help="directories to search recursively")
    ap.add_argument("--out", metavar="PATH", help="markdown file to write (default: DIR/report.md of the first DIR)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        path = run(args.dirs, args.out)
    except ReportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
