"""Two evaluations of the same bank rows, condition by condition: success with Wilson intervals, the paired 2x2
table and exact McNemar p, failure modes, and the physical quantities of each (median / p90 of per-episode maxima).

    python tools/compare_results.py A/results.csv B/results.csv [--names A,B] [--n N]

A and B are results.csv files of `bookrl.evaluate` (or of a protocol run) on the same bank; only the condition
ids both hold are compared (--n: the first N of them). Typical uses: two controllers, two checkpoints, or one
controller under two physics settings (experiments/deployment/results/movable_window.md).
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

from bookrl.analysis.stats import paired_table, wilson_interval
from bookrl.cli import cli_guard
from bookrl.errors import require
from bookrl.evaluation import distribution, read_results, stuck_releases

# results fields summarised side by side (per-episode maxima or final values)
QUANTITIES = ("neighbour_disp_mm", "lateral_overlap_mm", "peak_force_n", "max_slip_mm")


def _show(d: dict | None) -> str:
    return "not measured" if d is None else f"{d['median']:.2f} / {d['p90']:.2f} (max {d['max']:.2f})"


def _rows(path: Path) -> dict[int, dict]:
    require(path.is_file(), f"{path}: not found (a results.csv of bookrl.evaluate)")
    return {r["id"]: r for r in read_results(path)}


def compare(a: dict[int, dict], b: dict[int, dict], names: tuple[str, str], n: int | None = None) -> list[str]:
    ids = sorted(set(a) & set(b))
    require(ids, "the two results share no condition id")
    ids = ids[:n] if n else ids
    t = paired_table([a[i]["success"] for i in ids], [b[i]["success"] for i in ids])
    out = [f"{len(ids)} conditions in both"]
    for name, rows, k in ((names[0], a, t["both_succeed"] + t["a_only"]), (names[1], b, t["both_succeed"] + t["b_only"])):
        lo, hi = wilson_interval(k, len(ids))
        modes = Counter(rows[i]["failure_mode"] for i in ids if not rows[i]["success"])
        out.append(f"{name}: {100 * k / len(ids):.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]  failures {dict(modes.most_common())}")
    out.append(
        f"both succeed {t['both_succeed']}, both fail {t['both_fail']}, only {names[0]} {t['a_only']}, "
        f"only {names[1]} {t['b_only']}; exact McNemar p = {t['p_value']:.3g}"
    )
    fired = [stuck_releases([rows[i] for i in ids]) or 0 for rows in (a, b)]
    if any(fired):  # env.control.stuck_release (bookrl.control.stuck) made some releases
        out.append(f"released by the stuck rule: {names[0]} {fired[0]}, {names[1]} {fired[1]}")
    same = sum(a[i]["failure_mode"] == b[i]["failure_mode"] for i in ids)
    out.append(f"same outcome (failure mode or success) in {same} of {len(ids)}")
    for q in QUANTITIES:
        da, db = (distribution([rows[i].get(q, float("nan")) for i in ids]) for rows in (a, b))
        out.append(f"{q} median / p90: {names[0]} {_show(da)}; {names[1]} {_show(db)}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--names", default="A,B", help="two labels, comma-separated")
    ap.add_argument("--n", type=int, default=None, help="compare only the first N shared conditions")
    args = ap.parse_args(argv)
    names = tuple(args.names.split(","))
    require(len(names) == 2, f"--names={args.names!r} not allowed; give two labels, e.g. nominal,residual")
    require(args.n is None or args.n > 0, f"--n={args.n} not allowed; must be a positive integer")
    print("\n".join(compare(_rows(args.a), _rows(args.b), names, args.n)))
    return 0


if __name__ == "__main__":
    sys.exit(cli_guard(main)())  # a BookRLError (a missing file, bad --names): one line on stderr, exit code 2
