"""The report's sections, each a list of markdown lines: the results table beside the paper's numbers, the
failure modes, the physical quantities behind each rate, the paired study and the figures."""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

from bookrl.analysis import paper
from bookrl.analysis.labels import CONTACT_SUMMARY
from bookrl.analysis.stats import seed_aggregate, wilson_interval
from bookrl.reporting.groups import Group, condition_label, duplicate_seeds, sort_key


def _pct(x: float, digits: int = 2) -> str:
    return f"{100.0 * x:.{digits}f}"


def _ours(rows: list[dict]) -> str:
    if len(rows) == 1:
        r = rows[0]
        return f"{_pct(r['success_rate'])} [{_pct(r['ci_low'], 1)}, {_pct(r['ci_high'], 1)}]"
    agg = seed_aggregate([r["success_rate"] for r in rows])
    return f"{_pct(agg['mean'])} ± {_pct(agg['sd'])} ({agg['n_seeds']} seeds)"


def _n(rows: list[dict]) -> str:
    ns = sorted({r["n"] for r in rows})
    if len(ns) == 1:
        return str(ns[0]) if len(rows) == 1 else f"{ns[0]} × {len(rows)}"
    return "/".join(str(r["n"]) for r in rows)


def _md_link(target: str) -> str:
    return f"<{target}>" if any(ch in target for ch in " ()<>") else target


def results_table(groups: dict[Group, list[dict]], warnings: list[str]) -> list[str]:
    lines = ["| protocol | condition | controller | ours (%) | n | paper (%) |", "|---|---|---|---|---|---|"]
    for key in sorted(groups, key=sort_key):
        g = groups[key]
        dup = duplicate_seeds(key, g)
        if dup:
            warnings.append(dup)
        quote = key.paper_quote() or "—"
        lines.append(f"| {key.protocol} | {condition_label(key)} | {key.controller_label()} | {_ours(g)} | {_n(g)} | {quote} |")
    return lines + [""]


def failure_table(groups: dict[Group, list[dict]]) -> list[str]:
    failure_groups = [(k, g) for k, g in groups.items() if any(r.get("failures") for r in g)]
    if not failure_groups:
        return []
    lines = [
        "## Failure modes (counts summed over seeds)",
        "",
        "| protocol | condition | controller | failures |",
        "|---|---|---|---|",
    ]
    for key, g in sorted(failure_groups, key=lambda kg: sort_key(kg[0])):
        tot: dict[str, int] = defaultdict(int)
        for r in g:
            for mode, cnt in (r.get("failures") or {}).items():
                tot[str(mode)] += int(cnt)
        txt = ", ".join(f"{m}: {c}" for m, c in sorted(tot.items(), key=lambda mc: -mc[1]))
        lines.append(f"| {key.protocol} | {condition_label(key)} | {key.controller_label()} | {txt} |")
    return lines + [""]


# summary key -> column (per-episode maxima, median / p90 / max over the run)
PHYSICS_COLUMNS = {key: column for key, (_, column) in CONTACT_SUMMARY.items()}


def _median_p90(g: list[dict], key: str) -> str:
    """'median / p90' of a per-episode maximum (the mean over seeds of each); '—' where a run did not measure it."""
    dists = [r.get(key) for r in g]
    if not dists or any(not isinstance(d, dict) for d in dists):
        return "—"
    med = sum(float(d["median"]) for d in dists) / len(dists)
    p90 = sum(float(d["p90"]) for d in dists) / len(dists)
    return f"{med:.2f} / {p90:.2f}"


def physics_table(groups: dict[Group, list[dict]]) -> list[str]:
    """The physical quantities behind each success rate: how deep the book sank into the shelf, how hard it
    pushed, how far it slid in the hand (bookrl.evaluation: every results row has its episode's maxima)."""
    measured = [(k, g) for k, g in groups.items() if any(isinstance(r.get(c), dict) for r in g for c in PHYSICS_COLUMNS)]
    if not measured:
        return []
    lines = [
        "## Physical quantities (per-episode maxima: median / p90 over conditions; several seeds: their mean)",
        "",
        "| protocol | condition | controller | " + " | ".join(PHYSICS_COLUMNS.values()) + " |",
        "|---|---|---|" + "---|" * len(PHYSICS_COLUMNS),
    ]
    for key, g in sorted(measured, key=lambda kg: sort_key(kg[0])):
        cells = " | ".join(_median_p90(g, c) for c in PHYSICS_COLUMNS)
        lines.append(f"| {key.protocol} | {condition_label(key)} | {key.controller_label()} | {cells} |")
    return lines + [""]


def paired_section(pr: dict, out_path: Path) -> list[str]:
    t, a, b = pr["table"], pr["a"], pr["b"]
    n = int(t["n"])
    rel = os.path.relpath(pr["_path"], out_path.parent)
    lines = [
        f"## Paired protocol ({rel})",
        "",
        f"Outcomes over {n} matched conditions: both succeed {int(t['both_succeed'])}, "
        f"both fail {int(t['both_fail'])}, {a} only {int(t['a_only'])}, {b} only "
        f"{int(t['b_only'])}; exact McNemar p = {float(t['p_value']):.4g} "
        f"(paper: p = {paper.paired_table()['p_value']}).",
        "",
        f"Paper: {paper.paired_outcomes()}.",
        "",
        "| level | controller | ours (%) | n | paper (%) |",
        "|---|---|---|---|---|",
    ]
    if n > 0:
        for name, k in ((a, int(t["both_succeed"]) + int(t["a_only"])), (b, int(t["both_succeed"]) + int(t["b_only"]))):
            lo, hi = wilson_interval(k, n)
            lines.append(
                f"| overall | {name} | {_pct(k / n, 1)} [{_pct(lo, 1)}, {_pct(hi, 1)}] | {n} | "
                f"{paper.paired_rate('overall', name) or '—'} |"
            )
    for level, rates in pr["marginal"].items():
        for name, rate in rates.items():
            try:
                shown = _pct(float(rate), 1)
            except (TypeError, ValueError):
                shown = str(rate)
            lines.append(f"| {level} | {name} | {shown} | — | {paper.paired_rate(level, name) or '—'} |")
    return lines + [""]


def figure_links(pngs: list[Path], out_path: Path) -> list[str]:
    if not pngs:
        return []
    lines = ["## Figures", ""]
    for p in pngs:
        rel = Path(os.path.relpath(p.resolve(), out_path.parent.resolve())).as_posix()
        lines.append(f"- [{rel}]({_md_link(rel)})")
    return lines + [""]
