"""Collect the honest-insertion evaluations into one table (markdown) and copy their summaries.

    python experiments/honest_insertion/collect.py RUNS_ROOT [--copy-to DIR]
    python experiments/honest_insertion/collect.py --train RUN_DIR [RUN_DIR ...]   # a fine-tuning run's course

RUNS_ROOT holds one `bookrl.evaluate` run directory per evaluation (each with summary.json), named
CONTROLLER_BANK (run.sh writes them so). Prints, per run: the task verdict, the paper verdict, the failure
composition and the lateral overlap over all episodes and over the successes. --copy-to copies every
summary.json to DIR/NAME.json (the current result summaries the docs cite).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path


def _dist(d) -> str:
    return "-" if not d else f"{d['median']:.2f} / {d['p90']:.2f} / {d['max']:.2f}"


def rows(root: Path):
    for summary in sorted(root.glob("*/summary.json")):
        yield summary.parent.name, json.loads(summary.read_text())


def _csv(path: Path) -> list[tuple[int, float]]:
    if not path.is_file():
        return []
    return [(int(a), float(b)) for a, b in (line.split(",")[:2] for line in path.read_text().split())]


def training_course(run: Path, every: int = 250_000) -> None:
    """The periodic evaluation (task verdict) and, every `every` transitions, the trailing rollout success and the
    failure composition (share of the failed episodes) from a run's CSV logs."""
    sc = run / "logs" / "scalars"
    print(
        f"{run.name}: periodic evaluation (task verdict):",
        ", ".join(f"{f / 1e6:.2f}M {v:.3f}" for f, v in _csv(sc / "eval" / "success.csv")),
    )
    success = _csv(sc / "rollout" / "success_trailing.csv")
    modes = {p.stem: dict(_csv(p)) for p in sorted((sc / "rollout" / "failure_frac").glob("*.csv"))}
    print("| frames | trailing rollout success | " + " | ".join(modes) + " |")
    print("|---" * (2 + len(modes)) + "|")
    last = -every
    for f, v in success:
        if f - last >= every:
            last = f
            print(f"| {f / 1e6:.2f}M | {v:.3f} | " + " | ".join(f"{modes[m].get(f, float('nan')):.2f}" for m in modes) + " |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("root", type=Path, nargs="?")
    ap.add_argument("--copy-to", type=Path, default=None)
    ap.add_argument("--train", type=Path, nargs="+", default=None)
    args = ap.parse_args()
    if args.train:
        for run in args.train:
            training_course(run)
        return
    print("| run | n | task verdict | paper verdict | failures | overlap all: median / p90 / max (mm) | overlap successes |")
    print("|---|---|---|---|---|---|---|")
    for name, s in rows(args.root):
        failures = ", ".join(f"{k} {v}" for k, v in sorted(s["failures"].items(), key=lambda kv: -kv[1]))
        print(
            f"| {name} | {s['n']} | {100 * s['success_rate']:.2f} % | {100 * s['success_rate_paper']:.2f} % | {failures} | "
            f"{_dist(s.get('overlap_mm'))} | {_dist(s.get('overlap_mm_successes'))} |"
        )
        if args.copy_to is not None:
            args.copy_to.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(args.root / name / "summary.json", args.copy_to / f"{name}.json")


if __name__ == "__main__":
    main()
