"""Success beside contact fidelity for every results CSV of a protocol or evaluation run.

    python experiments/contact_fidelity/fidelity_table.py outputs/.../clearance [--first 100]

Reads RUN_DIR/results/*.csv (protocol runs) or RUN_DIR/results.csv (evaluate) and prints one markdown
row per file: success rate, per-episode deepest lateral overlap (median / p90 / max), vertical
overlap (p90 / max) and peak shelf force (median / p90 / max). --first N: only the first N rows
(the bank's first N conditions), as `eval.n=N` would run them. The last column counts only the
successes whose deepest lateral overlap stayed within --valid-mm (default: the task verdict's 0.5 mm, env.success.max_overlap_mm):
what the success rate would be if a success bought by sinking into a neighbour did not count.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np


def stats(rows, key):
    """median / p90 / max, unrounded (evaluation.distribution rounds to 3 decimals for its JSON)."""
    v = np.array([float(r[key]) for r in rows])
    return np.median(v), np.percentile(v, 90), v.max()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--first", type=int, default=None)
    ap.add_argument("--valid-mm", type=float, default=0.5)
    args = ap.parse_args()
    files = sorted((args.run_dir / "results").glob("*.csv")) or [args.run_dir / "results.csv"]
    print(
        f"| results | n | success | overlap median / p90 / max (mm) | vertical p90 / max (mm) | force median / p90 / max (N) "
        f"| success with overlap <= {args.valid_mm} mm |"
    )
    print("|---|---|---|---|---|---|---|")
    for f in files:
        with open(f) as fh:
            rows = list(csv.DictReader(fh))
        rows = sorted(rows, key=lambda r: int(r["id"]))[: args.first]
        succ = np.mean([r["success"] == "True" for r in rows])
        valid = np.mean([r["success"] == "True" and float(r["lateral_overlap_mm"]) <= args.valid_mm for r in rows])
        o, v, fo = stats(rows, "lateral_overlap_mm"), stats(rows, "vertical_overlap_mm"), stats(rows, "peak_force_n")
        print(
            f"| {f.stem} | {len(rows)} | {succ:.1%} | {o[0]:.2f} / {o[1]:.2f} / {o[2]:.2f} | {v[1]:.2f} / {v[2]:.2f} "
            f"| {fo[0]:.0f} / {fo[1]:.0f} / {fo[2]:.0f} | {valid:.1%} |"
        )


if __name__ == "__main__":
    main()
