"""What the protocols write beside the per-run results CSVs: the bank protocols' figures (with the paper's
values as markers), and the paired protocol's paired_conditions.csv, paired_table.csv / .md and paired.json."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from bookrl.analysis import paper
from bookrl.analysis.stats import wilson_interval


def draw_figures(p, points: list[dict], summaries: list[dict], out_dir: Path) -> list[str]:
    """controller_bars per point (figure: bars) or robustness_curves over the points (figure: curves),
    with the paper's values (bookrl.analysis.paper) as markers."""
    from bookrl.analysis.figures import controller_bars, robustness_curves

    controllers = list(dict.fromkeys(s["controller"] for s in summaries))
    if not controllers:
        return []
    by = {}
    for s in summaries:
        by.setdefault((s["controller"], s["bank"]), []).append(s["success_rate"])
    written = []
    if str(p.figure) == "bars":
        for pt in points:
            res = {c: by[(c, pt["bank"])] for c in controllers if (c, pt["bank"]) in by}
            stem = str(p.name) if len(points) == 1 else f"{p.name}_{pt['bank']}"
            ref = paper.point_percents(str(p.name), pt["x"])
            png, _ = controller_bars(res, out_dir, stem=stem, title=str(p.title), paper=ref or None)
            written.append(str(png))
        return written
    if len(points) < 2:  # one job of a multirun: the collector draws the sweep when all jobs are done
        return written
    xs = [float(pt["x"]) for pt in points]
    series = {c: [by.get((c, pt["bank"]), []) for pt in points] for c in controllers}
    ref = {}
    for c in controllers:
        vals = [paper.point_percents(str(p.name), pt["x"]).get(c) for pt in points]
        if any(v is not None for v in vals):
            ref[c] = vals
    png, _ = robustness_curves(xs, series, str(p.xlabel), out_dir, stem=str(p.name), paper=ref or None, title=str(p.title))
    written.append(str(png))
    return written


def _write_conditions_csv(path: Path, rows, res_a, res_b, names: tuple[str, str], levels) -> None:
    """One line per condition: its design and both controllers' outcomes."""
    a, b = names
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "id",
                "level",
                "clearance_mm",
                "slot",
                "lateral_mm",
                "yaw_deg",
                "slot_lateral_mm",
                "slot_yaw_deg",
                f"{a}_success",
                f"{a}_failure",
                f"{b}_success",
                f"{b}_failure",
                f"{a}_success_paper",
                f"{b}_success_paper",
            ]
        )
        for i, (ra, rb) in enumerate(zip(res_a, res_b)):
            w.writerow(
                [
                    i,
                    levels[int(rows["level"][i])],
                    round(float(rows["clearance_m"][i]) * 1000, 3),
                    int(rows["slot_index"][i]),
                    round(float(rows["p_lateral"][i]) * 1000, 3),
                    round(float(np.degrees(rows["p_yaw"][i])), 3),
                    round(float(rows["e_lateral"][i]) * 1000, 3),
                    round(float(np.degrees(rows["e_yaw"][i])), 3),
                    int(ra["success"]),
                    ra["failure_mode"],
                    int(rb["success"]),
                    rb["failure_mode"],
                    int(ra["success_paper"]),
                    int(rb["success_paper"]),
                ]
            )


def _table_head(names: tuple[str, str]) -> list[str]:
    a, b = names
    return [
        "level",
        "clearance_mm",
        "n",
        f"{a}_success",
        f"{a}_rate",
        f"{b}_success",
        f"{b}_rate",
        "both_succeed",
        "both_fail",
        f"{a}_only",
        f"{b}_only",
        "mcnemar_p",
    ]


def _table_lines(tables) -> list[list]:
    """One line per level, then overall (columns of _table_head)."""
    lines = []
    for name, t in list(tables["levels"].items()) + [("overall", tables["overall"])]:
        lines.append(
            [
                name,
                f"{t['clearance_mm']:g}" if "clearance_mm" in t else "-",
                t["n"],
                t["both_succeed"] + t["a_only"],
                f"{t['rate_a']:.3f}",
                t["both_succeed"] + t["b_only"],
                f"{t['rate_b']:.3f}",
                t["both_succeed"],
                t["both_fail"],
                t["a_only"],
                t["b_only"],
                f"{t['p_value']:.4g}",
            ]
        )
    return lines


def _table_md(names: tuple[str, str], tables, meta) -> str:
    """paired_table.md: the table beside the paper's discordant counts, then the per-location rates."""
    a, b = names
    o, pt = tables["overall"], paper.paired_table()
    head = _table_head(names)
    md = [
        f"# Paired protocol: {a} (A) vs {b} (B)",
        "",
        f"{meta['robot']}, {meta['control_hz']} Hz control, {meta['neighbours']} neighbours, "
        f"perceived-slot error {meta['slot_error']}, book pose {meta['book_pose']}, checkpoint {meta['checkpoint']}. "
        f"Exact two-sided McNemar on the {o['a_only'] + o['b_only']} "
        f"discordant pairs: p = {o['p_value']:.4g} (paper: {pt['b_only']} vs {pt['a_only']}, p = {pt['p_value']}).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    md += ["| " + " | ".join(str(x) for x in line) + " |" for line in _table_lines(tables)]
    md += ["", "Per shelf location (blocking factor):", "", f"| slot | n | {a} | {b} |", "|---|---|---|---|"]
    for slot, t in tables["locations"].items():
        md.append(f"| {slot} | {t['n']} | {t['rate_a']:.3f} | {t['rate_b']:.3f} |")
    return "\n".join(md) + "\n"


def _level_summaries(rows, res_a, res_b, names: tuple[str, str], levels, tables, meta) -> list[dict]:
    """One report summary per (controller, level): rate, Wilson interval, failure counts."""
    summaries = []
    for name, res in zip(names, (res_a, res_b)):
        for li, level in enumerate(levels):
            sel = [r for r, lv in zip(res, rows["level"]) if lv == li]
            if not sel:
                continue
            k = sum(r["success"] for r in sel)
            lo, hi = wilson_interval(k, len(sel))
            modes = [r["failure_mode"] for r in sel if not r["success"]]
            summaries.append(
                {
                    "protocol": "paired",
                    "controller": name,
                    "robot": meta["robot"],
                    "level": level,
                    "n": len(sel),
                    "clearance_mm": float(tables["levels"][level]["clearance_mm"]),
                    "success_rate": k / len(sel),
                    "success_rate_paper": sum(r["success_paper"] for r in sel) / len(sel),
                    "ci_low": lo,
                    "ci_high": hi,
                    "failures": {m: modes.count(m) for m in sorted(set(modes))},
                    "checkpoint": meta["checkpoint"] if name == names[1] else None,
                    **({"transfer": meta["transfer"]} if name == names[1] and meta.get("transfer") else {}),
                }
            )
    return summaries


def write_paired(out_dir: Path, rows, res_a, res_b, names: tuple[str, str], levels, tables, meta) -> dict:
    """paired_conditions.csv, paired_table.csv / .md and paired.json (the report's input) into out_dir."""
    a, b = names
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_conditions_csv(out_dir / "paired_conditions.csv", rows, res_a, res_b, names, levels)
    with open(out_dir / "paired_table.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(_table_head(names))
        w.writerows(_table_lines(tables))
    (out_dir / "paired_table.md").write_text(_table_md(names, tables, meta))
    o = tables["overall"]
    paired = {
        "protocol": "paired",
        "controller_a": a,
        "controller_b": b,
        "table": {k: o[k] for k in ("both_succeed", "both_fail", "a_only", "b_only", "p_value", "n")},
        # the same 2x2 table and McNemar test on the paper's verdict (identical with fixed neighbours)
        "table_paper": {k: tables["overall_paper"][k] for k in ("both_succeed", "both_fail", "a_only", "b_only", "p_value", "n")},
        "marginal": {lv: {a: t["rate_a"], b: t["rate_b"]} for lv, t in tables["levels"].items()},
        "levels": tables["levels"],
        "locations": tables["locations"],
        "summaries": _level_summaries(rows, res_a, res_b, names, levels, tables, meta),
        **meta,
    }
    (out_dir / "paired.json").write_text(json.dumps(paired, indent=1))
    return paired
