"""2 collectors against 1 on the same conditions: each run's task-verdict success rate with its Wilson 95 % interval,
whether the 2-collector rate lies inside the 1-collector run's interval (the check), and the paired McNemar test on
the matched conditions; the benchmark's figures beside them when results/bench_2_vs_1.json exists.

    python experiments/collector_scaling/compare.py TWO_DIR ONE_DIR RESULTS_DIR   -> RESULTS_DIR/learning.md

TWO_DIR / ONE_DIR: bookrl.evaluate outputs (summary.json, results.csv) of the two runs on the same bank rows.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

from bookrl.analysis.stats import paired_table, wilson_interval


def outcomes(run: Path) -> dict[int, bool]:
    with open(run / "results.csv") as f:
        return {int(r["id"]): r["success"] == "True" for r in csv.DictReader(f)}


def row(name: str, out: dict[int, bool]) -> tuple[str, tuple[float, float], float]:
    k, n = sum(out.values()), len(out)
    lo, hi = wilson_interval(k, n)
    return f"| {name} | {n} | {100 * k / n:.1f} | [{100 * lo:.1f}, {100 * hi:.1f}] |", (lo, hi), k / n


def main(two: Path, one: Path, results: Path) -> str:
    a, b = outcomes(two), outcomes(one)
    if sorted(a) != sorted(b):
        raise SystemExit(f"error: {two} and {one} hold different conditions; evaluate both on the same bank rows")
    ids = sorted(a)
    line_two, _, rate_two = row("2 collectors (multiprocess)", a)
    line_one, (lo, hi), _ = row("1 collector (local)", b)
    paired = paired_table([a[i] for i in ids], [b[i] for i in ids])
    inside = lo <= rate_two <= hi
    lines = [
        "# 2 collectors against 1: the learning check",
        "",
        f"train=quick, seed 0; the first {len(ids)} conditions of {json.loads((two / 'summary.json').read_text())['bank']}, "
        "task verdict.",
        "",
        "| run | conditions | success % | Wilson 95 % |",
        "|---|---|---|---|",
        line_two,
        line_one,
        "",
        f"2-collector rate inside the 1-collector run's interval: **{'yes' if inside else 'no'}**. Paired on the same "
        f"conditions: {paired['a_only']} succeed with 2 collectors only, {paired['b_only']} with 1 only, McNemar "
        f"p = {paired['p_value']:.3f}.",
    ]
    bench = results / "bench_2_vs_1.json"
    if bench.is_file():
        d = json.loads(bench.read_text())
        r = d["reference"]
        lines += [
            "",
            f"## Throughput, side by side in one run (bookrl.bench bench.mode=train, best of {d['repeats']} each)",
            "",
            "| configuration | train transitions/s | collection transitions/s | update s per batch |",
            "|---|---|---|---|",
            f"| {d['num_collectors']} collectors ({d['collector_backend']}), {d['num_workers']} scene workers each | "
            f"{d['train_tps']:.0f} | {d['collect_tps']:.0f} | {d['update_s_per_batch']:.2f} |",
            f"| {r['num_collectors']} collector ({r['collector_backend']}), {r['num_workers']} scene workers | "
            f"{r['train_tps']:.0f} | {r['collect_tps']:.0f} | {r['update_s_per_batch']:.2f} |",
            "",
            f"Ratio: **{d['train_ratio_vs_reference']:.3f}x**.",
        ]
    text = "\n".join(lines) + "\n"
    (results / "learning.md").write_text(text)
    return text


if __name__ == "__main__":
    print(main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])))
