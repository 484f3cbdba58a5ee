"""TorchRL's PPO against SB3's: per learner, mean +- sample SD over seeds of each bank's success rate (task and paper
verdicts), Welch's t-test between the learners, the failure composition, and the learning curves side by side.

    python experiments/learner_crosscheck/compare.py RESULTS_DIR RUNS_DIR

RESULTS_DIR/<learner>_s<seed>/<bank>/summary.json are bookrl.evaluate summaries; RUNS_DIR/crosscheck_<learner>_s<seed>
are parked runs (their logs/scalars/rollout/success_trailing.csv). Writes RESULTS_DIR/comparison.md and
RESULTS_DIR/learning_curves.png.
"""

from __future__ import annotations

import json
import sys
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats


def load(results: Path) -> dict:
    """{(learner, bank): [summary, ...]} in seed order."""
    out = defaultdict(list)
    for run in sorted(p for p in results.iterdir() if p.is_dir()):
        learner, _, seed = run.name.rpartition("_s")
        for bank in sorted(p for p in run.iterdir() if (p / "summary.json").is_file()):
            s = json.loads((bank / "summary.json").read_text())
            out[(learner, bank.name)].append({**s, "seed": int(seed)})
    return out


def mean_sd(values) -> str:
    v = np.asarray(values, float) * 100
    return f"{v.mean():.2f} +- {v.std(ddof=1):.2f}" if len(v) > 1 else f"{v.mean():.2f}"


def table(data: dict) -> list[str]:
    lines = ["| bank | learner | seeds | task verdict % | paper verdict % | per seed (task) |", "|---|---|---|---|---|---|"]
    for (learner, bank), runs in sorted(data.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        task = [r["success_rate"] for r in runs]
        paper = [r["success_rate_paper"] for r in runs]
        per = " / ".join(f"{100 * t:.1f}" for t in task)
        lines.append(f"| {bank} | {learner} | {len(runs)} | {mean_sd(task)} | {mean_sd(paper)} | {per} |")
    return lines


def labels(data: dict) -> list[str]:
    """The learners (and ablation variants, <learner>_<variant>) present, torchrl and sb3 first."""
    found = {learner for learner, _ in data}
    return [x for x in ("torchrl", "sb3") if x in found] + sorted(found - {"torchrl", "sb3"})


def welch(data: dict) -> list[str]:
    lines = ["", "| bank | difference of means, points | Welch t | p |", "|---|---|---|---|"]
    others = [x for x in labels(data) if x != "torchrl"]
    for bank in sorted({b for _, b in data}):
        a = [r["success_rate"] for r in data.get(("torchrl", bank), [])]
        for other in others:
            b = [r["success_rate"] for r in data.get((other, bank), [])]
            if len(a) > 1 and len(b) > 1:
                t, p = stats.ttest_ind(a, b, equal_var=False)
                lines.append(f"| {bank} | torchrl - {other}: {100 * (np.mean(a) - np.mean(b)):+.2f} | {t:.2f} | {p:.3f} |")
    return lines


def failures(data: dict) -> list[str]:
    lines = ["", "| bank | learner | failures over all seeds (mode: count) |", "|---|---|---|"]
    for (learner, bank), runs in sorted(data.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        total = defaultdict(int)
        for r in runs:
            for mode, n in (r.get("failures") or {}).items():
                total[mode] += int(n)
        shown = ", ".join(f"{m}: {n}" for m, n in sorted(total.items(), key=lambda kv: -kv[1])) or "none"
        lines.append(f"| {bank} | {learner} | {shown} |")
    return lines


def throughput(runs_dir: Path, names) -> list[str]:
    """Each run's transitions per second over its chunks (tools/park_run.py's chunks.json): the runs are trained one
    after the other by run.sh, so on an otherwise idle machine these are side by side."""
    lines = ["", "| learner | runs | transitions / s (mean +- SD over runs) |", "|---|---|---|"]
    for learner in names:
        tps = []
        for run in sorted(runs_dir.glob(f"crosscheck_{learner}_s*")):
            rec = json.loads((run / "chunks.json").read_text())
            tps.append(rec["frames"] / rec["total_wall_s"])
        if tps:
            sd = f" +- {np.std(tps, ddof=1):.0f}" if len(tps) > 1 else ""
            lines.append(f"| {learner} | {len(tps)} | {np.mean(tps):.0f}{sd} |")
    return lines


def curves(runs_dir: Path, out: Path, names) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.linspace(0, 3.0e6, 61)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for learner, colour in zip(names, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")):
        ys = []
        for run in sorted(runs_dir.glob(f"crosscheck_{learner}_s*")):
            f = run / "logs" / "scalars" / "rollout" / "success_trailing.csv"
            if f.is_file():
                xy = np.loadtxt(f, delimiter=",", ndmin=2)
                ys.append(np.interp(grid, xy[:, 0], xy[:, 1], left=np.nan))
        if ys:
            y = np.asarray(ys)
            with warnings.catch_warnings():  # grid points before a run's first log are NaN: they stay NaN, silently
                warnings.simplefilter("ignore", RuntimeWarning)
                m, sd = np.nanmean(y, 0), (np.nanstd(y, 0, ddof=1) if len(ys) > 1 else np.zeros(len(grid)))
            ax.plot(grid / 1e6, m, color=colour, label=f"{learner} ({len(ys)} seeds)")
            ax.fill_between(grid / 1e6, m - sd, m + sd, color=colour, alpha=0.2)
    ax.set_xlabel("transitions (M)")
    ax.set_ylabel("trailing rollout success")
    if ax.lines:
        ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main(argv=None) -> int:
    results, runs_dir = (Path(a) for a in (sys.argv[1:] if argv is None else argv))
    data = load(results)
    md = ["# TorchRL's PPO against SB3's, train=quick (3M transitions), mean +- sample SD over seeds", ""]
    names = labels(data)
    md += table(data) + welch(data) + failures(data) + throughput(runs_dir, names)
    (results / "comparison.md").write_text("\n".join(md) + "\n")
    curves(runs_dir, results / "learning_curves.png", names)
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
