"""2 collectors against 1 on the same conditions, per training seed and over the seeds: each run's task-verdict
success rate with its Wilson 95 % interval, whether the 2-collector rate lies inside the 1-collector run's interval of
the same seed, the paired McNemar test on the matched conditions, and, with two seeds or more on each side, mean +-
sample SD and Welch's t-test between the configurations; the benchmark's figures when results/bench_2_vs_1.json exists.

    python experiments/collector_scaling/compare.py RESULTS_DIR REF_RESULTS_DIR   -> RESULTS_DIR/learning.md

RESULTS_DIR/collectors2_quick_s<seed>/<bank> and REF_RESULTS_DIR/torchrl_s<seed>/<bank> are bookrl.evaluate outputs
(summary.json, results.csv) on the same bank rows (REF: the learner cross-check's 1-collector TorchRL runs). A
variant (run.sh's VARIANT), collectors2_quick_<variant>_s<seed> against torchrl_<variant>_s<seed>, gets a section of
its own.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

from bookrl.analysis.stats import paired_table, wilson_interval

BANK = "controller_3mm"


def outcomes(run: Path) -> dict[int, bool]:
    with open(run / "results.csv") as f:
        return {int(r["id"]): r["success"] == "True" for r in csv.DictReader(f)}


def seeds(root: Path, prefix: str) -> dict[int, dict[int, bool]]:
    out = {}
    for d in sorted(root.glob(f"{prefix}_s*")):
        if d.name.rpartition("_s")[0] == prefix and (d / BANK / "results.csv").is_file():
            out[int(d.name.rpartition("_s")[2])] = outcomes(d / BANK)
    return out


def pct(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def per_seed(two: dict, one: dict) -> list[str]:
    lines = [
        "| seed | conditions | 2 collectors % [Wilson 95 %] | 1 collector % [Wilson 95 %] | 2 inside 1's interval | "
        "2 only / 1 only | McNemar p |",
        "|---|---|---|---|---|---|---|",
    ]
    for seed in sorted(set(two) | set(one)):
        a, b = two.get(seed), one.get(seed)
        if a is None or b is None:
            have = "2 collectors" if a is not None else "1 collector"
            lines.append(f"| {seed} | | | | only the {have} run is evaluated | | |")
            continue
        if sorted(a) != sorted(b):
            raise SystemExit(f"error: seed {seed}: the two runs hold different conditions; evaluate both on the same rows")
        ids = sorted(a)
        ka, kb, n = sum(a.values()), sum(b.values()), len(ids)
        lo, hi = wilson_interval(kb, n)
        paired = paired_table([a[i] for i in ids], [b[i] for i in ids])
        inside = "yes" if lo <= ka / n <= hi else "no"
        lines.append(
            f"| {seed} | {n} | {pct(ka, n)} | {pct(kb, n)} | {inside} | {paired['a_only']} / {paired['b_only']} | "
            f"{paired['p_value']:.3f} |"
        )
    return lines


def over_seeds(two: dict, one: dict) -> list[str]:
    rate = lambda runs: [100 * np.mean(list(r.values())) for r in runs.values()]  # noqa: E731
    ra, rb = rate(two), rate(one)
    lines = ["", "| configuration | seeds | success %, mean +- sample SD | per seed |", "|---|---|---|---|"]
    for name, r in (("2 collectors (multiprocess)", ra), ("1 collector (local)", rb)):
        sd = f" +- {np.std(r, ddof=1):.2f}" if len(r) > 1 else ""
        lines.append(f"| {name} | {len(r)} | {np.mean(r):.2f}{sd} | {' / '.join(f'{x:.1f}' for x in r)} |")
    if len(ra) > 1 and len(rb) > 1:
        t, p = stats.ttest_ind(ra, rb, equal_var=False)
        lines += ["", f"Difference of means (2 - 1): {np.mean(ra) - np.mean(rb):+.2f} points, Welch t = {t:.2f}, p = {p:.3f}."]
    return lines


def bench(results: Path) -> list[str]:
    f = results / "bench_2_vs_1.json"
    if not f.is_file():
        return []
    d = json.loads(f.read_text())
    r = d["reference"]
    return [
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


def variants(results: Path) -> list[str]:
    """'' (the recorded float32 runs) first, then every VARIANT run.sh trained (collectors2_quick_<variant>_s<seed>)."""
    found = {d.name.rpartition("_s")[0].removeprefix("collectors2_quick") for d in results.glob("collectors2_quick*_s*")}
    return sorted(found, key=lambda v: (v != "", v))


def main(results: Path, ref: Path) -> str:
    lines = [
        "# 2 collectors against 1: the learning check",
        "",
        f"train=quick; the first 500 conditions of {BANK}, task verdict; the same training seed on both sides of a row",
        "(the scenario streams differ: collector j draws its own rows of the seed).",
    ]
    for v in variants(results):
        two, one = seeds(results, f"collectors2_quick{v}"), seeds(ref, f"torchrl{v}")
        title = "float32 observation statistics (both sides)" if v == "" else f"variant {v.lstrip('_')} (both sides)"
        lines += ["", f"## {title}", "", *per_seed(two, one), *over_seeds(two, one)]
    lines += bench(results)
    text = "\n".join(lines) + "\n"
    (results / "learning.md").write_text(text)
    return text


if __name__ == "__main__":
    print(main(Path(sys.argv[1]), Path(sys.argv[2])))
